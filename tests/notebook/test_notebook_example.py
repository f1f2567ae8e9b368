"""examples/notebook.ipynb executed headless (nbclient, a real kernel): it
launches P = 2 on builtin:phantom, shows the viewer and changes the style; the
widget's frame then equals a client snapshot of the same state (exactly: both
PNG) and the offline render of that view and style (within 1/255). Also
``cluster.launch`` itself: options checked like ``npr-cluster launch``, every
rank gone after the block."""

from __future__ import annotations

import json
import time
from pathlib import Path

import nbformat
import numpy as np
import pytest
from nbclient import NotebookClient

import cluster
from cluster.errors import UserError
from testkit import need
from testkit.services import MPIEXEC, render_offline

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "notebook.ipynb"

PROBE = """
import json as _json
import numpy as _np
from cluster.client import Client as _Client
_widget = viewer.snapshot()
with _Client(service.address, timeout=60) as _c:
    _still, _header = _c.frame("png")
    _hello = _c.hello()
_np.save({out!r} + "/widget.npy", _widget)
_np.save({out!r} + "/client.npy", _still)
with open({out!r} + "/state.json", "w") as _f:
    _json.dump({{"view": _hello["view"], "style": _hello["style"],
               "final": viewer.frame_quality.is_final, "pids": service.job.pids()}}, _f)
"""


def _need_mpi():
    if not MPIEXEC.is_file():
        need("mpi", "no mpiexec beside this Python")


@pytest.mark.mpi
@pytest.mark.gl
@pytest.mark.slow
@pytest.mark.timeout(300)
def test_example_notebook_runs_and_its_frame_matches(tmp_path, npr_cache):
    from cluster.volume import resolve

    _need_mpi()
    nb = nbformat.read(EXAMPLE, as_version=4)
    # Before the last cell (which stops the service), save what the test compares.
    nb.cells.insert(len(nb.cells) - 1, nbformat.v4.new_code_cell(PROBE.format(out=str(tmp_path))))
    NotebookClient(
        nb, timeout=240, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    ).execute()
    state = json.loads((tmp_path / "state.json").read_text())
    widget = np.load(tmp_path / "widget.npy")
    still = np.load(tmp_path / "client.npy")
    assert state["final"]
    assert widget.shape == (160, 160, 3)
    np.testing.assert_array_equal(widget, still)
    # The notebook's style changes reached the service.
    style, view = state["style"], state["view"]
    assert style["sets"][0]["silhouette"]["width"] == pytest.approx(0.4)
    assert style["background"] == [0.95, 0.95, 1.0]
    assert view["eye"] == [1.8, 1.2, 2.0]
    expected = render_offline(resolve("builtin:phantom@32", 2, 32, progress=False), view, style)
    assert expected.std() > 5
    assert np.abs(widget.astype(int) - expected.astype(int)).max() <= 1
    # The last cell stopped every rank.
    alive = [p for p in state["pids"] if Path(f"/proc/{p}").exists()]
    assert not alive, f"ranks still running: {alive}"


@pytest.mark.mpi
@pytest.mark.gl
@pytest.mark.timeout(180)
def test_launch_context_manager_stops_every_rank(npr_cache):
    from cluster.client import Client

    _need_mpi()
    doc = {"background": [0.2, 0.2, 0.2]}
    with cluster.launch("builtin:phantom@24", workers=2, brick=16, style=doc) as service:
        pids = service.job.pids()
        assert service.running
        with Client(service.address, timeout=60) as client:
            hello = client.hello()
        assert hello["workers"] == 2
        assert hello["style"]["background"] == [0.2, 0.2, 0.2]
        assert len(pids) >= 4  # timeout wrapper, mpiexec, host and workers
    assert not service.running
    deadline = time.monotonic() + 10
    while any(Path(f"/proc/{p}").exists() for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [p for p in pids if Path(f"/proc/{p}").exists()]


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"workers": 0}, "--workers must be at least 1"),
        ({"strategy": "nope"}, "strategy"),
        ({"brick": 4}, "--brick"),
        ({"web": 8080}, "no web gateway"),
        ({"colour": "red"}, "unknown option 'colour'"),
        ({"mpiexec": "/no/such/mpiexec"}, "not found"),
    ],
)
def test_launch_checks_options_like_the_command(kwargs, needle):
    with pytest.raises(UserError, match=needle):
        cluster.launch("builtin:phantom@24", **kwargs)
