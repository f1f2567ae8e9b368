"""cluster.volume: from an input volume to the prepared brick file (pure numpy + h5py).

::

    .h5 / .nrrd / .raw+.json / builtin:phantom
        | load()            readers.py, phantom.py       -> Volume (z, y, x)
        | prepare()         prepare.py
        |   Lloyd-Max       quantize.py   256 levels from a fine histogram
        |   k-d split       kdtree.py     one brick per worker, world transform
        |   gradients +     resample.py   central differences on ghosted regions,
        |   cubic resample                Catmull-Rom to B^3 texels
        |   normals         codebook.py   240 relaxed icosahedral directions, O(1) lookup
        v
    prepared .h5  (fileformat.py: write_prepared / open_prepared; cache.py: resolve)

    4-D HDF5 / 4-D NIfTI / OME-Zarr with t / TIFF hyperstack / folder of steps / builtin:series
        | open_series()     seriesreaders.py, seriesformats.py -> VolumeSeries (series.py)
        |                   T steps of one grid, each read when asked for (step(i))
        | prepare_series()  series_prep.py: shared tables from sampled steps, one step at a time
        v
    prepared series .h5 (series_file.py: write_series / open_prepared_series)

The file layout and the ``info --json`` keys are documented in docs/format.md.
"""

from .cache import resolve
from .codebook import NO_GRADIENT, codebook_errors, direction_index, directions
from .fileformat import PreparedFile, is_prepared, open_prepared, write_prepared
from .kdtree import World, kd_split
from .prepare import prepare
from .quantize import lloyd_max
from .readers import load
from .series import VolumeSeries
from .series_file import PreparedSeries, is_prepared_series, open_prepared_series
from .series_prep import prepare_series
from .seriesreaders import load_volume, open_series
from .stream import prepare_file
from .types import FORMAT_VERSION, Brick, Prepared, Volume, VolumeMeta

__all__ = [
    "FORMAT_VERSION",
    "NO_GRADIENT",
    "Brick",
    "Prepared",
    "PreparedFile",
    "PreparedSeries",
    "Volume",
    "VolumeMeta",
    "VolumeSeries",
    "World",
    "codebook_errors",
    "direction_index",
    "directions",
    "is_prepared",
    "kd_split",
    "lloyd_max",
    "load",
    "load_volume",
    "open_prepared",
    "open_prepared_series",
    "is_prepared_series",
    "open_series",
    "prepare",
    "prepare_file",
    "prepare_series",
    "resolve",
    "write_prepared",
]
