"""Read an input file (TOML or JSON) whole, as one error: a missing file, a folder, a FIFO, bytes
that are not UTF-8, text that does not parse are each one :class:`~cosim.infra.errors.InputError`
of the caller's type naming the file, never a traceback."""

import json
import os
import stat


def not_regular(mode):
    """Why a file of ``st_mode`` ``mode`` that is no directory is not read: ``"is a FIFO, not a
    regular file"`` (a socket, a character device, a block device)."""
    kinds = (
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
    )
    kind = next((name for test, name in kinds if test(mode)), "a special file")
    return f"is {kind}, not a regular file"


def _read_bytes(path, error_type, missing):
    """The bytes of the regular file ``path``; every way the read can fail raises ``error_type``."""
    source = str(path)
    try:
        # O_NONBLOCK: opening a FIFO with no writer must not hang; it is refused below as not a
        # file.
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise error_type(source, "", missing) from None
    except IsADirectoryError:
        raise error_type(source, "", "is a directory, not a file") from None
    except PermissionError:
        raise error_type(source, "", "cannot be read: permission denied") from None
    except OSError as exc:
        raise error_type(source, "", f"cannot be read: {exc.strerror or exc}") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise error_type(source, "", "is a directory, not a file")
        if not stat.S_ISREG(mode):
            raise error_type(source, "", not_regular(mode))
        chunks = []
        while chunk := os.read(fd, 1 << 20):
            chunks.append(chunk)
        return b"".join(chunks)
    except OSError as exc:
        raise error_type(source, "", f"cannot be read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)


def _decode(data, source, error_type):
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error_type(
            source,
            "",
            f"not a UTF-8 text file (byte {exc.start}: "
            f"{data[exc.start : exc.start + 1]!r}); is it binary?",
        ) from None


def read_toml(path, error_type, missing="no such file"):
    """Parse the TOML file ``path``.

    Raises
    ------
    InputError
        ``error_type(path, "", reason)`` when the file is missing, a directory, not a regular file,
        not readable (permissions, I/O error), not UTF-8 text (binary) or not valid TOML.
    """
    import tomllib

    source = str(path)
    text = _decode(_read_bytes(path, error_type, missing), source, error_type)
    if "\x00" in text:
        raise error_type(source, "", "contains NUL bytes: a binary file, not TOML")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error_type(source, "", f"not valid TOML: {exc}") from None
    except RecursionError:  # tomllib parses nested arrays and tables recursively
        raise error_type(
            source, "", "arrays or tables nested too deeply for the TOML reader"
        ) from None


def read_json(path, error_type, missing="no such file"):
    """Parse the JSON file ``path``; every failure is ``error_type(path, "", reason)`` as in
    :func:`read_toml`."""
    source = str(path)
    text = _decode(_read_bytes(path, error_type, missing), source, error_type)
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        raise error_type(source, "", f"not valid JSON: {str(exc)[:200]}") from None
