"""scripts/compare_outputs.py: a CSV that only gained columns is the same result; a changed,
lost or reordered value is not."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "compare_outputs.py"


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("compare_outputs_script", SCRIPT)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _dirs(tmp_path: Path, ref: str, new: str) -> tuple[Path, Path]:
    a, b = tmp_path / "ref", tmp_path / "new"
    a.mkdir(parents=True)
    b.mkdir(parents=True)
    (a / "trace_x.csv").write_text(ref)
    (b / "trace_x.csv").write_text(new)
    return a, b


def test_a_gained_column_is_identical_anything_else_differs(tmp_path: Path) -> None:
    compare = _script().compare
    ref = "t_s,x_m\n0.0,1.5\n0.1,1.75\n"
    cases = {
        "gained": ("t_s,x_m,camera_yaw_rad\n0.0,1.5,0.3\n0.1,1.75,0.4\n", []),
        "same": (ref, []),
        "value": ("t_s,x_m,camera_yaw_rad\n0.0,1.5,0.3\n0.1,1.76,0.4\n", ["DIFF trace_x.csv"]),
        "row": ("t_s,x_m,camera_yaw_rad\n0.0,1.5,0.3\n", ["DIFF trace_x.csv"]),
        "lost": ("t_s,camera_yaw_rad\n0.0,0.3\n0.1,0.4\n", ["DIFF trace_x.csv (columns ['x_m'])"]),
        "text": ("t_s,x_m,camera_yaw_rad\n0.0,1.50,0.3\n0.1,1.75,0.4\n", ["DIFF trace_x.csv"]),
    }
    for name, (new, expected) in cases.items():
        a, b = _dirs(tmp_path / name, ref, new)
        assert compare(a, b) == expected, name
