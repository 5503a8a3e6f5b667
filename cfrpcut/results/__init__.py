"""HDF5 results (one file per case) and their provenance; schema in docs/results-format.md."""

from cfrpcut.results.hdf5 import (  # noqa: F401
    SCHEMA_VERSION,
    ResultFile,
    ResultFileError,
    ResultWriter,
    check_result,
    partial_path,
    read_result,
    write_result,
)
