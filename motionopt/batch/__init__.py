"""Many motions at once: :func:`solve_many` on a local process pool or any
``concurrent.futures.Executor`` (a Dask cluster), batch files, resumable datasets, warm
starts from solved neighbours, sweeps and export."""

from .dataset import Dataset, load_dataset
from .many import FAILED, solve_many

__all__ = ["FAILED", "Dataset", "load_dataset", "solve_many"]
