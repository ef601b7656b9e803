"""ecaaf.io: output paths checked before any work, umask-honouring atomic writes, npz headers."""

from __future__ import annotations

import os
import stat
import zipfile
from pathlib import Path

import numpy as np
import pytest

from ecaaf.errors import InputError
from ecaaf.io import atomic_write_text, check_output_dir, check_output_file, npz_declared_arrays


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_atomic_writes_honour_the_umask(tmp_path: Path, mask: int) -> None:
    """Every output used to be created 0600 (mkstemp); now 0666 less the umask, like the shell."""
    old = os.umask(mask)
    try:
        atomic_write_text(tmp_path / "sub" / "a.txt", "x")
        atomic_write_text(tmp_path / "sub" / "a.txt", "y")  # replacing keeps the rule
    finally:
        os.umask(old)
    p = tmp_path / "sub" / "a.txt"
    assert p.read_text() == "y"
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask
    assert [q.name for q in p.parent.iterdir()] == ["a.txt"]  # no temporary left


def test_a_failed_write_leaves_nothing(tmp_path: Path) -> None:
    from ecaaf.io import atomic_write

    def boom(fh: object) -> None:
        raise RuntimeError("disk gone")

    with pytest.raises(RuntimeError):
        atomic_write(tmp_path / "a.bin", boom)
    assert list(tmp_path.iterdir()) == []


def test_output_paths_below_a_regular_file_are_refused(tmp_path: Path) -> None:
    f = tmp_path / "f"
    f.write_text("keep")
    for bad in (f / "out.json", f / "deeper" / "out.json"):
        with pytest.raises(InputError, match=f"{f} is a file, not a directory"):
            check_output_file(bad)
        with pytest.raises(InputError, match=f"{f} is a file, not a directory"):
            check_output_dir(bad.parent / "dir")
    with pytest.raises(InputError, match="is a file"):
        check_output_dir(f)
    with pytest.raises(InputError, match="is a directory"):
        check_output_file(tmp_path)
    assert f.read_text() == "keep"
    # Parents that do not exist yet are fine: they are created at write time.
    assert check_output_file(tmp_path / "a" / "b" / "c.json") == tmp_path / "a" / "b" / "c.json"
    assert check_output_dir(tmp_path / "x" / "y") == tmp_path / "x" / "y"
    assert not (tmp_path / "a").exists() and not (tmp_path / "x").exists()  # checking writes nothing


def test_a_dangling_symlink_on_the_way_is_refused(tmp_path: Path) -> None:
    (tmp_path / "link").symlink_to(tmp_path / "nowhere")
    with pytest.raises(InputError, match="broken symbolic link"):
        check_output_dir(tmp_path / "link" / "out")


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_an_unwritable_directory_is_refused(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(InputError, match="not writable"):
            check_output_file(ro / "x" / "a.json")
    finally:
        ro.chmod(0o700)


def _npz_declaring(path: Path, arrays: dict[str, tuple[tuple[int, ...], str]]) -> None:
    """An .npz whose members declare these shapes and dtypes but hold no data (as a hostile or
    truncated archive may): what numpy would inflate them to is in the header alone."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, (shape, dtype) in arrays.items():
            with zf.open(f"{name}.npy", "w") as fh:
                np.lib.format.write_array_header_1_0(
                    fh, {"descr": np.dtype(dtype).str, "fortran_order": False, "shape": shape}
                )


def test_npz_headers_give_the_inflated_sizes_without_reading_data(tmp_path: Path) -> None:
    real = tmp_path / "real.npz"
    np.savez_compressed(real, a=np.zeros((30, 40)), q=np.ones(7, np.int8), s=np.float64(2.0))
    got = npz_declared_arrays(real)
    assert got == {"a": ((30, 40), "<f8", 9600), "q": ((7,), "|i1", 7), "s": ((), "<f8", 8)}
    huge = tmp_path / "huge.npz"
    _npz_declaring(huge, {"lower_m": ((200_000, 300_000), "<f8")})
    assert huge.stat().st_size < 1000
    assert npz_declared_arrays(huge)["lower_m"][2] == 200_000 * 300_000 * 8  # 447 GiB, not read


def test_npz_with_objects_or_foreign_members_is_refused(tmp_path: Path) -> None:
    obj = tmp_path / "obj.npz"
    _npz_declaring(obj, {"a": ((3,), "O")})
    with pytest.raises(InputError, match="Python objects"):
        npz_declared_arrays(obj)
    other = tmp_path / "other.npz"
    with zipfile.ZipFile(other, "w") as zf:
        zf.writestr("readme.txt", "hello")
    with pytest.raises(InputError, match=r"not a \.npy array"):
        npz_declared_arrays(other)
