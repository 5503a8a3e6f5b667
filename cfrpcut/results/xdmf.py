"""XDMF (version 3) index of a result file, so that ParaView opens its frames as a time series.

`write_xdmf("case.h5")` writes `case.xdmf` beside the result: a temporal collection with one
uniform grid per `/frames/NNNNN` group (docs/results-format.md), each with its own geometry
(particles and nodes move) and every per-node dataset of the frame as a node attribute.
The heavy data stay in the result file: the XDMF only points at its datasets
(`case.h5:/frames/00000/position_m`). Read-only on the result; nothing in it changes.

Topology per frame:
- FE mesh: when the frame has an `elements` (or `connectivity`) dataset (ne, k) of node
  indices, or the file a `/mesh/elements` dataset shared by every frame: Triangle (k = 3),
  Quadrilateral (k = 4 in 2D), Tetrahedron (k = 4 in 3D), Hexahedron (k = 8). Datasets of
  the frame with ne rows (and not n) become cell attributes.
- otherwise particles: Polyvertex, one vertex per node.

A small companion file `case.xdmf.h5` holds what the result does not have in a form every
reader takes: the Polyvertex connectivity 0..n−1 (one dataset per particle count) and
uint8 copies of boolean fields (h5py stores bool as an HDF5 enum, which the XDMF library
cannot convert to a number). Both files are written under temporary names and renamed.

2D positions use GeometryType "XY"; vector fields (n, 2 | 3) AttributeType "Vector";
(n,) "Scalar". Frame scalars other than time (step, tool_x_m, ...) are written as
`Information` elements.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np

CONNECTIVITY_NAMES = ("elements", "connectivity")
SHARED_CONNECTIVITY = "/mesh/elements"
GEOMETRY_NAME = "position_m"


def xdmf_path_for(result_path) -> Path:
    """`case.h5` → `case.xdmf` (same directory)."""
    return Path(result_path).with_suffix(".xdmf")


def _number_type(dtype: np.dtype) -> tuple[str, str]:
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        return "Float", str(dtype.itemsize)
    if dtype.kind == "i":
        return "Int", str(dtype.itemsize)
    if dtype.kind in "ub":
        return "UInt", str(dtype.itemsize)
    raise TypeError(f"no XDMF number type for {dtype}")


def _data_item(parent, file_name: str, path: str, shape, dtype) -> ET.Element:
    nt, prec = _number_type(dtype)
    item = ET.SubElement(parent, "DataItem", {
        "Dimensions": " ".join(str(int(s)) for s in shape),
        "NumberType": nt, "Precision": prec, "Format": "HDF",
    })
    item.text = f"{file_name}:{path}"
    return item


def _topology_type(k: int, dim: int) -> str:
    table = {(3, 2): "Triangle", (4, 2): "Quadrilateral", (3, 3): "Triangle", (4, 3): "Tetrahedron",
             (8, 3): "Hexahedron", (2, 2): "Polyline", (2, 3): "Polyline"}
    if (k, dim) not in table:
        raise ValueError(f"no XDMF topology for {k}-node elements in {dim}D")
    return table[(k, dim)]


def _is_bool(ds) -> bool:
    return ds.dtype == np.bool_ or h5py.check_enum_dtype(ds.dtype) == {"FALSE": 0, "TRUE": 1}


def write_xdmf(result_path, xdmf_path=None) -> Path:
    """Write the XDMF index (and its companion) of a result file; returns the XDMF's path.

    Raises FileNotFoundError for a missing result and ValueError for a file without
    `/frames` or a frame without `position_m`.
    """
    result_path = Path(result_path)
    if not result_path.is_file():
        raise FileNotFoundError(f"{result_path}: no such result file")
    xdmf_path = Path(xdmf_path) if xdmf_path is not None else xdmf_path_for(result_path)
    side_path = xdmf_path.with_name(xdmf_path.name + ".h5")
    rel_result = os.path.relpath(result_path.resolve(), xdmf_path.resolve().parent)
    rel_side = side_path.name
    tmp_side = side_path.with_name(f".{side_path.name}.partial")
    tmp_xdmf = xdmf_path.with_name(f".{xdmf_path.name}.partial")

    root = ET.Element("Xdmf", {"Version": "3.0", "xmlns:xi": "http://www.w3.org/2001/XInclude"})
    domain = ET.SubElement(root, "Domain")
    coll = ET.SubElement(domain, "Grid", {"Name": "frames", "GridType": "Collection",
                                          "CollectionType": "Temporal"})
    try:
        with h5py.File(result_path, "r") as f, h5py.File(tmp_side, "w") as side:
            if "frames" not in f:
                raise ValueError(f"{result_path}: no /frames group")
            shared = f[SHARED_CONNECTIVITY] if SHARED_CONNECTIVITY in f else None
            names = sorted(f["frames"])
            for name in names:
                _frame_grid(coll, f, side, f"/frames/{name}", name, shared, rel_result, rel_side)
        tree = ET.ElementTree(root)
        ET.indent(tree, space="  ")
        with open(tmp_xdmf, "wb") as fh:
            tree.write(fh, encoding="utf-8", xml_declaration=True)
        os.replace(tmp_side, side_path)
        os.replace(tmp_xdmf, xdmf_path)
    except BaseException:
        for p in (tmp_side, tmp_xdmf):
            try:
                p.unlink()
            except FileNotFoundError:
                pass
        raise
    return xdmf_path


def _frame_grid(coll, f, side, gpath, name, shared, rel_result, rel_side):
    g = f[gpath]
    if GEOMETRY_NAME not in g:
        raise ValueError(f"{f.filename}: frame {name} has no {GEOMETRY_NAME}")
    pos = g[GEOMETRY_NAME]
    n, dim = int(pos.shape[0]), int(pos.shape[1])
    grid = ET.SubElement(coll, "Grid", {"Name": f"frame_{name}", "GridType": "Uniform"})
    t = g.attrs.get("time_s", None)
    ET.SubElement(grid, "Time", {"Value": repr(float(t)) if t is not None else str(int(name))})

    conn = None
    for cname in CONNECTIVITY_NAMES:
        if cname in g:
            conn = g[cname]
    if conn is None and shared is not None:
        conn = shared
    ne = None
    if conn is not None:
        ne, k = int(conn.shape[0]), int(conn.shape[1])
        top = ET.SubElement(grid, "Topology", {"TopologyType": _topology_type(k, dim),
                                               "NumberOfElements": str(ne), "NodesPerElement": str(k)})
        _data_item(top, rel_result, conn.name, conn.shape, conn.dtype)
    else:
        key = f"polyvertex_{n}"
        if key not in side:
            side.create_dataset(key, data=np.arange(n, dtype=np.int32 if n < 2**31 else np.int64))
        top = ET.SubElement(grid, "Topology", {"TopologyType": "Polyvertex", "NumberOfElements": str(n),
                                               "NodesPerElement": "1"})
        _data_item(top, rel_side, f"/{key}", (n,), side[key].dtype)
    geo = ET.SubElement(grid, "Geometry", {"GeometryType": "XY" if dim == 2 else "XYZ"})
    _data_item(geo, rel_result, pos.name, pos.shape, pos.dtype)

    for dname in sorted(g):
        ds = g[dname]
        if dname == GEOMETRY_NAME or ds is conn or dname in CONNECTIVITY_NAMES or not isinstance(ds, h5py.Dataset):
            continue
        if ds.ndim not in (1, 2) or ds.shape[0] not in (n, ne):
            continue  # not a per-node or per-element field
        center = "Node" if ds.shape[0] == n else "Cell"
        kind = "Scalar" if ds.ndim == 1 else ("Vector" if ds.shape[1] in (2, 3) else "Matrix")
        att = ET.SubElement(grid, "Attribute", {"Name": dname, "AttributeType": kind, "Center": center})
        if _is_bool(ds):
            key = f"{gpath}/{dname}"
            side.create_dataset(key, data=ds[()].astype(np.uint8))
            _data_item(att, rel_side, key, ds.shape, np.uint8)
        else:
            _data_item(att, rel_result, ds.name, ds.shape, ds.dtype)
    for k, v in sorted(g.attrs.items()):
        if k == "time_s" or k.startswith("__"):
            continue
        if isinstance(v, bytes):
            v = v.decode("utf-8")
        ET.SubElement(grid, "Information", {"Name": str(k), "Value": str(np.asarray(v).tolist())})
