"""Controllers flown in the loop: the paper's ISM/UIO law."""
