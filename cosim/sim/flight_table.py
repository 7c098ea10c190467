"""A flight's time series as named numpy columns, written to parquet with pyarrow alone.

A run reads its table column by column (the metrics, the twins' columns, the report's figures) and
writes it once; importing pandas for that cost about a sixth of a ``cosim run`` process (issue 22).
:class:`FlightTable` holds the columns in their order and writes ``timeseries.parquet`` with the
same bytes ``pandas.DataFrame.to_parquet(path, index=False)`` wrote for the same columns: the same
Arrow schema, compression and ``pandas`` schema metadata, so ``pandas.read_parquet`` gives the
same DataFrame (``tests/test_flight_table.py`` compares the bytes). :meth:`FlightTable.to_pandas`
gives the DataFrame the flight's callers and tests use.
"""

import json

import numpy as np


class FlightTable:
    """Named columns of equal length, in order: a block of float64 columns, boolean columns at
    their places among them, and columns appended after.

    Parameters
    ----------
    names : sequence of str
        Names of the columns of ``values``, in order.
    values : ndarray (rows, len(names))
        float64 values; the table keeps views of its columns (no copy).
    inserts : sequence of (int, str, ndarray), optional
        Columns inserted at a position, in order, each ``(position, name, values)``; position as in
        ``pandas.DataFrame.insert`` at the time of its insertion.
    """

    def __init__(self, names, values, inserts=()):
        self._block = (list(names), values)
        self._inserts = [(int(p), str(n), np.asarray(v)) for p, n, v in inserts]
        self._appended = []  # (name, values) set after construction
        order = list(names)
        for position, name, _ in self._inserts:
            order.insert(position, name)
        columns = {name: values[:, j] for j, name in enumerate(names)}
        columns.update({name: v for _, name, v in self._inserts})
        self._columns = {name: columns[name] for name in order}
        self._rows = int(values.shape[0])

    @classmethod
    def from_columns(cls, columns):
        """A table of ``columns`` (name -> 1-D values, in order): the float64 ones as the block,
        the others inserted at their places (a table rebuilt from recorded rows)."""
        names, floats, inserts = [], [], []
        for position, (name, values) in enumerate(columns.items()):
            values = np.asarray(values)
            if values.dtype == np.float64:
                names.append(name)
                floats.append(values)
            else:
                inserts.append((position, name, values))
        rows = len(next(iter(columns.values()))) if columns else 0
        block = np.column_stack(floats) if floats else np.empty((rows, 0))
        return cls(names, block.reshape(rows, len(names)), inserts)

    @property
    def columns(self):
        """The column names, in order (a tuple)."""
        return tuple(self._columns)

    def __len__(self):
        return self._rows

    def __contains__(self, name):
        return name in self._columns

    def __getitem__(self, name):
        """One column's values (an ndarray over the rows, not to be written to)."""
        return self._columns[name]

    def __setitem__(self, name, values):
        """Append (or replace) a column of ``len(self)`` values."""
        values = np.asarray(values)
        if values.shape != (self._rows,):
            raise ValueError(f"column {name!r} has shape {values.shape}, not ({self._rows},)")
        self._columns[name] = values
        self._appended = [(n, v) for n, v in self._appended if n != name] + [(name, values)]

    def to_pandas(self):
        """The table as a ``pandas.DataFrame``, built as the flight loop built it before (the float
        block without a copy, then the insertions and the appended columns)."""
        import pandas as pd

        names, values = self._block
        frame = pd.DataFrame(values, columns=names, copy=False)
        for position, name, column in self._inserts:
            frame.insert(position, name, column)
        for name, column in self._appended:
            frame[name] = column
        return frame

    def to_arrow(self):
        """The table as a ``pyarrow.Table`` with pandas' schema metadata (see the module
        docstring)."""
        import pyarrow as pa

        arrays = [_arrow_array(pa, name, v) for name, v in self._columns.items()]
        schema = pa.schema(
            [pa.field(name, a.type) for name, a in zip(self._columns, arrays)],
            metadata={b"pandas": self._pandas_metadata(pa.__version__)},
        )
        return pa.Table.from_arrays(arrays, schema=schema)

    def write_parquet(self, path):
        """Write the table to ``path`` as ``DataFrame.to_parquet(path, index=False)`` did (its
        pyarrow engine's defaults: snappy compression)."""
        import pyarrow.parquet as pq

        pq.write_table(self.to_arrow(), path, compression="snappy")

    def _pandas_metadata(self, pyarrow_version):
        """The ``pandas`` schema metadata ``pyarrow.Table.from_pandas(frame, preserve_index=False)``
        writes for this table's columns (pyarrow's ``pandas_compat.construct_metadata``): each
        column's name and numpy dtype, no index, the pandas version pandas readers check."""
        from importlib import metadata

        try:
            pandas_version = metadata.version("pandas")
        except metadata.PackageNotFoundError:  # pandas is a dependency; a reader without it
            pandas_version = None  # reads the Arrow schema alone
        columns = [
            {
                "name": name,
                "field_name": name,
                "pandas_type": str(v.dtype),  # float64 and bool: pandas' names are numpy's
                "numpy_type": str(v.dtype),
                "metadata": None,
            }
            for name, v in self._columns.items()
        ]
        return json.dumps(
            {
                "index_columns": [],
                "column_indexes": [],
                "columns": columns,
                "attributes": {},
                "creator": {"library": "pyarrow", "version": pyarrow_version},
                "pandas_version": pandas_version,
            }
        ).encode("utf8")


def _arrow_array(pa, name, values):
    """One column as a ``pyarrow.Array`` from its buffers: ``pyarrow.array(ndarray)`` asks whether
    it was handed a pandas object and imports pandas to answer. float64 values are shared as they
    are, a NaN marked null as ``Table.from_pandas`` marks it (a twin's rows past its stop; pandas
    reads a null back as NaN); booleans are packed to Arrow's bits."""
    if values.dtype == np.float64:
        data = np.ascontiguousarray(values)
        missing = np.isnan(data)
        nulls = int(missing.sum())
        valid = pa.py_buffer(np.packbits(~missing, bitorder="little")) if nulls else None
        return pa.Array.from_buffers(
            pa.float64(), len(data), [valid, pa.py_buffer(data)], null_count=nulls
        )
    if values.dtype == np.bool_:
        bits = np.packbits(values, bitorder="little")
        return pa.Array.from_buffers(pa.bool_(), len(values), [None, pa.py_buffer(bits)])
    raise TypeError(
        f"column {name!r}: dtype {values.dtype} (a flight table holds float64 and bool)"
    )
