"""XDMF index of a result file: every DataItem resolves to its HDF5 dataset; meshio reads it."""

import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest

from cfrpcut.results import write_result
from cfrpcut.results.xdmf import write_xdmf

meshio = pytest.importorskip("meshio")


def sph_frames(n=50, n_frames=4, dim=2, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 1e-5, (n, dim))
    out = []
    for k in range(n_frames):
        v = rng.normal(0.0, 0.1, (n, dim))
        x = x + 1e-7 * v  # the particles move: every frame has its own geometry
        out.append({
            "time_s": 1e-9 * k, "step": 10 * k, "tool_x_m": 1e-7 * k,
            "position_m": x.copy(), "velocity_m_per_s": v,
            "phase": rng.integers(0, 3, n).astype(np.int8),
            "damage": rng.uniform(0, 1, n), "eps_pl": rng.uniform(0, 0.1, n),
            "von_mises_Pa": rng.uniform(0, 1e8, n), "alive": rng.uniform(0, 1, n) > 0.1,
        })
    return out


def fem_frames(nx=4, ny=3, n_frames=3):
    xs, ys = np.meshgrid(np.arange(nx + 1) * 1e-6, np.arange(ny + 1) * 1e-6)
    nodes = np.column_stack([xs.ravel(), ys.ravel()])
    el = np.array([[j * (nx + 1) + i, j * (nx + 1) + i + 1, (j + 1) * (nx + 1) + i + 1, (j + 1) * (nx + 1) + i]
                   for j in range(ny) for i in range(nx)], dtype=np.int32)
    out = []
    for k in range(n_frames):
        p = nodes * (1.0 + 0.01 * k)
        alive_el = np.ones(el.shape[0], bool)
        alive_el[: k] = False
        out.append({"time_s": 2e-9 * k, "position_m": p, "velocity_m_per_s": 0.01 * k * p,
                    "eps_pl": np.full(nodes.shape[0], 0.01 * k), "elements": el,
                    "element_alive": alive_el, "element_damage": np.linspace(0, 1, el.shape[0]) * k})
    return out


def write(tmp_path, frames, name="case.h5"):
    return write_result(tmp_path / name, config_yaml="method: sph\n", provenance={"host": "test"},
                        history={"time_s": np.arange(3.0)}, frames=frames)


def resolve(xdmf_path, item):
    """The array a DataItem points at (HDF format, path relative to the XDMF file)."""
    assert item.get("Format") == "HDF"
    fname, h5path = item.text.strip().split(":")
    with h5py.File(Path(xdmf_path).parent / fname, "r") as f:
        ds = f[h5path]
        dims = tuple(int(d) for d in item.get("Dimensions").split())
        assert dims == ds.shape
        kind = {"f": "Float", "i": "Int", "u": "UInt", "b": "UInt"}[np.dtype(ds.dtype).kind]
        assert item.get("NumberType") == kind
        assert int(item.get("Precision")) == ds.dtype.itemsize
        return ds[()]


def expected(frame, name):
    a = np.asarray(frame[name])
    return a.astype(np.float32) if a.dtype.kind == "f" else a  # the writer stores floats as float32


def test_sph_time_series_every_dataitem_resolves(tmp_path):
    frames = sph_frames()
    res = write(tmp_path, frames)
    xp = write_xdmf(res)
    assert xp == tmp_path / "case.xdmf"
    root = ET.parse(xp).getroot()
    assert root.tag == "Xdmf" and root.get("Version").startswith("3")
    coll = root.find("Domain/Grid")
    assert coll.get("GridType") == "Collection" and coll.get("CollectionType") == "Temporal"
    grids = coll.findall("Grid")
    assert len(grids) == len(frames)
    n_items = 0
    for fr, g in zip(frames, grids):
        assert float(g.find("Time").get("Value")) == fr["time_s"]
        top = g.find("Topology")
        assert top.get("TopologyType") == "Polyvertex"
        np.testing.assert_array_equal(resolve(xp, top.find("DataItem")), np.arange(50))
        geo = g.find("Geometry")
        assert geo.get("GeometryType") == "XY"
        np.testing.assert_array_equal(resolve(xp, geo.find("DataItem")), expected(fr, "position_m"))
        names = set()
        for att in g.findall("Attribute"):
            names.add(att.get("Name"))
            assert att.get("Center") == "Node"
            np.testing.assert_array_equal(resolve(xp, att.find("DataItem")), expected(fr, att.get("Name")))
        assert names == {"velocity_m_per_s", "phase", "damage", "eps_pl", "von_mises_Pa", "alive"}
        n_items += 2 + len(names)
    assert n_items == len(root.findall(".//DataItem"))  # no DataItem left unchecked
    # the geometry differs per frame (each grid has its own)
    paths = {g.find("Geometry/DataItem").text for g in grids}
    assert len(paths) == len(frames)


def test_meshio_reads_fields_and_times(tmp_path):
    frames = sph_frames(n=30, n_frames=3, dim=3, seed=2)
    xp = write_xdmf(write(tmp_path, frames))
    with meshio.xdmf.TimeSeriesReader(xp) as reader:
        points, cells = reader.read_points_cells()
        np.testing.assert_array_equal(points, expected(frames[0], "position_m"))
        assert cells[0].type == "vertex" and cells[0].data.size == 30
        assert reader.num_steps == 3
        for k, fr in enumerate(frames):
            t, pd, _ = reader.read_data(k)
            assert t == fr["time_s"]
            for name in ("velocity_m_per_s", "phase", "damage", "eps_pl", "von_mises_Pa"):
                np.testing.assert_array_equal(pd[name], expected(fr, name))
            np.testing.assert_array_equal(pd["alive"].astype(bool), fr["alive"])


def test_fem_quadrilaterals_with_cell_fields(tmp_path):
    frames = fem_frames()
    xp = write_xdmf(write(tmp_path, frames, "fem.h5"))
    root = ET.parse(xp).getroot()
    grids = root.findall("Domain/Grid/Grid")
    for fr, g in zip(frames, grids):
        top = g.find("Topology")
        assert top.get("TopologyType") == "Quadrilateral" and top.get("NodesPerElement") == "4"
        np.testing.assert_array_equal(resolve(xp, top.find("DataItem")), fr["elements"])
        np.testing.assert_array_equal(resolve(xp, g.find("Geometry/DataItem")), expected(fr, "position_m"))
        centers = {a.get("Name"): a.get("Center") for a in g.findall("Attribute")}
        assert centers == {"velocity_m_per_s": "Node", "eps_pl": "Node",
                           "element_alive": "Cell", "element_damage": "Cell"}
        for a in g.findall("Attribute"):
            np.testing.assert_array_equal(resolve(xp, a.find("DataItem")).astype(expected(fr, a.get("Name")).dtype),
                                          expected(fr, a.get("Name")))
    with meshio.xdmf.TimeSeriesReader(xp) as reader:
        points, cells = reader.read_points_cells()
        assert cells[0].type == "quad"
        np.testing.assert_array_equal(cells[0].data, frames[0]["elements"])
        for k, fr in enumerate(frames):
            t, pd, cd = reader.read_data(k)
            assert t == fr["time_s"]
            np.testing.assert_array_equal(pd["eps_pl"], expected(fr, "eps_pl"))
            np.testing.assert_array_equal(cd["element_damage"][0], expected(fr, "element_damage"))
            np.testing.assert_array_equal(cd["element_alive"][0].astype(bool), fr["element_alive"])


def test_shared_mesh_connectivity_and_errors(tmp_path):
    frames = fem_frames()
    el = frames[0]["elements"]
    for fr in frames:
        del fr["elements"]
    res = write(tmp_path, frames, "shared.h5")
    with h5py.File(res, "a") as f:  # a solver writing the mesh once, under /mesh
        f.create_dataset("mesh/elements", data=el)
    xp = write_xdmf(res)
    for g in ET.parse(xp).getroot().findall("Domain/Grid/Grid"):
        item = g.find("Topology/DataItem")
        assert item.text.endswith(":/mesh/elements")
        np.testing.assert_array_equal(resolve(xp, item), el)
    with pytest.raises(FileNotFoundError):
        write_xdmf(tmp_path / "missing.h5")
    assert not list(tmp_path.glob(".*partial"))
