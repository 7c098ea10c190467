"""Preallocated time-series recorder: one float array sized from duration and rate, one row per
controller tick, converted to a pandas DataFrame with ``block.signal`` column names at the end.

Blocks reserve named column groups once (:meth:`Recorder.group`, giving a slice). The loop keeps
one staging row (:meth:`Recorder.staging_row`) whose groups the blocks fill in place through views
made once, and copies it into the array as one row assignment per tick (``rec.data[i] = row``), so
recording never allocates. Internal groups (``internal=True``) are working columns of the loop that
:meth:`to_frame` leaves out.
"""

import numpy as np

#: Where the next :meth:`Recorder.allocate` takes its array from: None (always, but in the forked
#: child of a contained run) a private one; there a function of the recorder that returns one in
#: shared memory, so the rows outlive a child that user code kills (:mod:`cosim.runs.contained`).
shared_rows = None


class Recorder:
    """Rows of float64 samples with named columns.

    Parameters
    ----------
    n_rows : int
        Capacity (number of samples); rows beyond :attr:`n` are dropped by :meth:`to_frame`.
    """

    def __init__(self, n_rows):
        self.n_rows = int(n_rows)
        self.columns = []
        self._bool_columns = set()
        self._internal_columns = set()
        self.data = None
        self.n = 0  # rows written so far (the loop advances it)

    def group(self, prefix, names, boolean=False, internal=False):
        """Reserve columns ``prefix.name`` for each name; returns their slice in :attr:`data`.

        ``boolean`` columns hold 0/1 floats; ``internal`` ones are left out of :meth:`to_frame`.
        """
        if self.data is not None:
            raise RuntimeError("all column groups must be declared before allocate()")
        start = len(self.columns)
        cols = [f"{prefix}.{name}" if prefix else name for name in names]
        duplicate = set(cols) & set(self.columns)
        if duplicate:
            raise ValueError(f"columns declared twice: {sorted(duplicate)}")
        self.columns.extend(cols)
        if boolean:
            self._bool_columns.update(cols)
        if internal:
            self._internal_columns.update(cols)
        return slice(start, len(self.columns))

    def allocate(self):
        """Allocate the array (NaN-filled) once all groups are declared."""
        if shared_rows is None:
            self.data = np.full((self.n_rows, len(self.columns)), np.nan)
        else:
            self.data = shared_rows(self)
        return self.data

    def staging_row(self, lead=0):
        """A NaN-filled row to fill in place and copy into :attr:`data` per tick.

        Parameters
        ----------
        lead : int
            Entries before the row proper, for a block whose output vector starts with values
            that are not recorded (its views then span both).

        Returns
        -------
        (buffer, row) : ndarray (lead + width,), ndarray (width,)
            ``row`` is ``buffer[lead:]``: column ``i`` of :attr:`data` is ``buffer[lead + i]``.
        """
        buffer = np.full(int(lead) + len(self.columns), np.nan)
        return buffer, buffer[int(lead) :]

    @property
    def bool_columns(self):
        """Names of the columns declared ``boolean`` (stored as 0/1 floats)."""
        return frozenset(self._bool_columns)

    @property
    def internal_columns(self):
        """Names of the columns declared ``internal`` (working columns, not in the frame)."""
        return frozenset(self._internal_columns)

    def column(self, name):
        """View of one column over the rows written so far."""
        return self.data[: self.n, self.columns.index(name)]

    def to_frame(self):
        """The rows written so far as a pandas DataFrame (boolean groups as bool columns)."""
        import pandas as pd

        kept = [i for i, name in enumerate(self.columns) if name not in self._internal_columns]
        frame = pd.DataFrame(self.data[: self.n, kept], columns=[self.columns[i] for i in kept])
        for name in self._bool_columns - self._internal_columns:
            frame[name] = frame[name].to_numpy() > 0.5
        return frame
