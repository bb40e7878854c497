"""Solution files: atomic saves, one clear error per kind of broken file, and the stored
track geometry that refuses a replay on an edited track."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from f1_marl.drivers.policies import load_baseline
from f1_marl.env.replay import replay_solution
from f1_marl.errors import SolutionFormatError
from f1_marl.ocp.solution import Solution
from f1_marl.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def baseline_file(tmp_path_factory) -> Path:
    """A copy of the stored Nash baseline (a real, complete solution file)."""
    path = tmp_path_factory.mktemp("sol") / "nash.npz"
    load_baseline("nash").save(path)
    return path


def _arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def _rewrite(src: Path, dst: Path, change) -> Path:
    """``dst``: the archive ``src`` with ``change(arrays)`` applied."""
    arrays = _arrays(src)
    change(arrays)
    np.savez(dst, **arrays)
    return dst


def test_save_is_atomic_when_interrupted(baseline_file, tmp_path, monkeypatch):
    path = tmp_path / "nash.npz"
    shutil.copy(baseline_file, path)
    good = path.read_bytes()
    solution = Solution.load(path)

    def torn_savez(file, **arrays):
        Path(file).write_bytes(b"PK\x03\x04 half an archive")
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez", torn_savez)
    with pytest.raises(KeyboardInterrupt):
        solution.save(path)
    monkeypatch.undo()
    assert path.read_bytes() == good  # the previous good file is intact
    assert [p.name for p in tmp_path.iterdir()] == ["nash.npz"]  # no temporary left
    Solution.load(path)


def test_save_appends_npz_and_round_trips_geometry(baseline_file, tmp_path):
    solution = Solution.load(baseline_file)
    path = solution.save(tmp_path / "copy")
    assert path.name == "copy.npz" and solution.path == path
    back = Solution.load(path)
    for key, value in solution.geometry.items():  # the round trip is exact
        np.testing.assert_array_equal(back.geometry[key], value)
    mesh = load_scenario("default").mesh()
    np.testing.assert_array_equal(back.geometry["w_left"], mesh.w_left)
    # the stored file's mesh against today's: the same up to the spline fit's rounding
    # (another scipy gives curvatures 1e-16 relative apart)
    np.testing.assert_allclose(back.geometry["curvature"], mesh.curvature, rtol=1e-12, atol=1e-15)
    back.check_mesh()  # no warning, no error


def test_save_refuses_non_finite_arrays(baseline_file, tmp_path):
    solution = Solution.load(baseline_file)
    solution.cars["B"].states[0, 7] = np.nan
    message = r"bad.npz: not saved: the nash solution \(status .*\) holds 1 non-finite value"
    with pytest.raises(SolutionFormatError, match=message + r".* array B/v, first at index 7"):
        solution.save(tmp_path / "bad.npz")
    assert not (tmp_path / "bad.npz").exists()


def _truncated(src: Path, dst: Path) -> Path:
    dst.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    return dst


def _npy(src: Path, dst: Path) -> Path:
    np.save(dst, np.zeros(3))
    return dst


def _missing_array(src: Path, dst: Path) -> Path:
    return _rewrite(src, dst, lambda a: a.pop("A/v"))


def _nan_array(src: Path, dst: Path) -> Path:
    def poison(a):
        a["B/E_b"] = a["B/E_b"].copy()
        a["B/E_b"][3] = np.nan

    return _rewrite(src, dst, poison)


def _inf_control(src: Path, dst: Path) -> Path:
    def poison(a):
        a["A/P_f"] = np.full_like(a["A/P_f"], np.inf)

    return _rewrite(src, dst, poison)


def _short_array(src: Path, dst: Path) -> Path:
    return _rewrite(src, dst, lambda a: a.update({"A/y": a["A/y"][:-5]}))


def _bad_meta(src: Path, dst: Path) -> Path:
    return _rewrite(src, dst, lambda a: a.update({"__meta__": np.array("{not json")}))


def _with_meta(src: Path, dst: Path, edit) -> Path:
    """``dst``: the archive ``src`` with ``edit(meta)`` applied to its metadata."""

    def change(arrays):
        meta = json.loads(str(arrays["__meta__"]))
        edit(meta)
        arrays["__meta__"] = np.array(json.dumps(meta))

    return _rewrite(src, dst, change)


def _meta_missing_field(src: Path, dst: Path) -> Path:
    return _with_meta(src, dst, lambda meta: meta.pop("cars"))


def _bad_scenario(src: Path, dst: Path) -> Path:
    return _with_meta(src, dst, lambda meta: meta["scenario"]["cars"][0]["params"].update(m=-5.0))


def _text(src: Path, dst: Path) -> Path:
    dst.write_text("lap,time\n1,80.1\n")
    return dst


def _png(src: Path, dst: Path) -> Path:
    dst.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(40))
    return dst


def _empty(src: Path, dst: Path) -> Path:
    dst.write_bytes(b"")
    return dst


def _objects(src: Path, dst: Path) -> Path:
    return _rewrite(src, dst, lambda a: a.update({"A/v": np.array([{"v": 1}], dtype=object)}))


def _plain_zip(src: Path, dst: Path) -> Path:
    import zipfile

    with zipfile.ZipFile(dst, "w") as archive:
        archive.writestr("notes.txt", "not a solution")
    return dst


def _folder(src: Path, dst: Path) -> Path:
    dst.mkdir()
    return dst


BROKEN = {
    "truncated.npz": (_truncated, r"damaged or truncated \.npz archive \(BadZipFile"),
    "array.npy": (_npy, r"single numpy array \(\.npy\)"),
    "missing.npz": (_missing_array, r"incomplete solution: missing array\(s\) A/v"),
    "nan.npz": (_nan_array, r"array B/E_b holds 1 non-finite value\(s\) .*index 3: refused"),
    "inf.npz": (_inf_control, r"array A/P_f holds \d+ non-finite"),
    "short.npz": (_short_array, r"array A/y has \d+ values, expected 300 \(the mesh's nodes\)"),
    "badmeta.npz": (_bad_meta, r"__meta__ entry is not valid JSON"),
    "nocars.npz": (_meta_missing_field, r"metadata field 'cars' must be a list"),
    "badscenario.npz": (_bad_scenario, r"its scenario cannot be read: .*\bm\b"),
    "results.csv": (_text, r"is a text file \(first line 'lap,time'\)"),
    "figure.png": (_png, r"is a PNG image"),
    "empty.npz": (_empty, r"is empty"),
    "objects.npz": (_objects, r"array A/v cannot be read: .*allow_pickle"),
    "plain.zip": (_plain_zip, r"member 'notes.txt' is not a numpy array"),
    "folder.npz": (_folder, r"is a folder"),
    "absent.npz": (lambda src, dst: dst, r"no such solution file"),
}


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_a_broken_file_is_one_clear_error(baseline_file, tmp_path, name):
    make, message = BROKEN[name]
    path = make(baseline_file, tmp_path / name)
    with pytest.raises(SolutionFormatError, match=message) as info:
        Solution.load(path)
    assert str(info.value).startswith(f"{path}: ")


def test_old_file_without_geometry_warns_but_replays(baseline_file, tmp_path):
    def strip(a):
        for key in ("ds", "curvature", "slope", "w_right", "w_left"):
            del a[f"mesh/{key}"]

    old = Solution.load(_rewrite(baseline_file, tmp_path / "old.npz", strip))
    assert old.geometry is None
    with pytest.warns(UserWarning, match=r"old.npz: saved without its track geometry"):
        report = replay_solution(old)
    assert report["consistent"]
    # a partial geometry is a broken file, not an old one
    partial = _rewrite(baseline_file, tmp_path / "partial.npz", lambda a: a.pop("mesh/slope"))
    with pytest.raises(SolutionFormatError, match=r"incomplete track geometry.*mesh/slope"):
        Solution.load(partial)


@pytest.fixture(scope="module")
def oval_solution(tmp_path_factory):
    """A single-car solve on a copy of the oval track file (coarse mesh), saved."""
    from f1_marl.games.single import solve_single

    folder = tmp_path_factory.mktemp("oval")
    track = folder / "oval.toml"
    shutil.copy(REPO / "tracks" / "oval.toml", track)
    solution = solve_single(load_scenario(track=str(track), mesh_n=40), "A")
    assert solution.converged
    return track, solution.save(folder / "single.npz")


def test_replay_after_the_track_file_changed_is_refused(oval_solution):
    track, path = oval_solution
    text = track.read_text()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a solution with its geometry: no warning
        assert replay_solution(Solution.load(path))["consistent"]
    try:
        track.write_text(text.replace("width_left = 6.0", "width_left = 4.5"))
        with pytest.raises(
            SolutionFormatError,
            match=r"single.npz: made on another version of track .*left widths \(up to 1.5 m\)",
        ):
            replay_solution(Solution.load(path))
        with pytest.raises(SolutionFormatError, match="left widths"):
            Solution.load(path, check_mesh=True)
        track.write_text(text.replace("length = 500.0", "length = 520.0"))  # both straights
        with pytest.raises(SolutionFormatError, match=r"single.npz: .* mesh nodes \(up to 40 m\)"):
            replay_solution(Solution.load(path))
        track.unlink()
        with pytest.raises(SolutionFormatError, match=r"single.npz: its track .* cannot be loaded"):
            replay_solution(Solution.load(path))
    finally:
        track.write_text(text)


def test_replay_errors_name_the_file(baseline_file, tmp_path):
    # the file's scenario has a car B that its trajectories do not include
    path = _with_meta(baseline_file, tmp_path / "one_car.npz", lambda m: m.update(cars=["A"]))
    message = r"one_car.npz: no trajectory for car\(s\) \['B'\] of its scenario"
    with pytest.raises(SolutionFormatError, match=message):
        replay_solution(Solution.load(path))


def test_off_track_steps_make_a_replay_inconsistent(oval_solution):
    import dataclasses

    _, path = oval_solution
    solution = Solution.load(path)
    # the same trajectory for a car 3 m wider: the states replay exactly, but the racing
    # line that touched the limits is now beyond them
    wide = solution.scenario.with_car("A", w_car=solution.cars["A"].params.w_car + 3.0)
    report = replay_solution(dataclasses.replace(solution, scenario=wide))
    assert report["max_abs_v_error"] < 1e-6 and report["projections"] == 0
    assert report["cars"]["A"]["off_track_steps"] > 0 and not report["consistent"]


# an interrupt landing in a ZipFile.__del__ is swallowed by Python ("Exception ignored")
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_ctrl_c_at_random_moments_of_a_save(baseline_file, tmp_path):
    """SIGALRM raising KeyboardInterrupt at random moments of ``save``: every interrupt
    stays a KeyboardInterrupt (np.savez would turn some into a ValueError), the target
    always loads, and no temporary file is left."""
    import random
    import signal
    import time

    solution = Solution.load(baseline_file)
    path = solution.save(tmp_path / "target.npz")
    start = time.perf_counter()
    solution.save(path)
    duration = time.perf_counter() - start

    def interrupt(*_):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, interrupt)
    rng = random.Random(1)
    interrupted = 0
    try:
        for _ in range(30):
            try:
                signal.setitimer(signal.ITIMER_REAL, rng.uniform(1e-4, duration))
                solution.save(path)
                signal.setitimer(signal.ITIMER_REAL, 0)
            except KeyboardInterrupt:
                interrupted += 1
            Solution.load(path)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert interrupted >= 10
    assert [p.name for p in tmp_path.iterdir()] == ["target.npz"]


@settings(
    max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    cut=st.one_of(st.none(), st.floats(min_value=0.0, max_value=1.0)),
    edits=st.lists(
        st.tuples(st.sampled_from(["head", "tail"]), st.integers(0, 5999), st.integers(0, 255)),
        max_size=6,
    ),
)
def test_corrupt_bytes_give_a_solution_or_one_clear_error(baseline_file, tmp_path, cut, edits):
    """Bytes overwritten in the zip headers (the first bytes: a local header; the last
    kilobytes: the central directory) and truncations: a loaded solution or one
    SolutionFormatError, never another exception."""
    data = bytearray(baseline_file.read_bytes())
    for region, offset, value in edits:
        data[offset % 600 if region == "head" else len(data) - 1 - offset] = value
    if cut is not None:
        data = data[: int(cut * len(data))]
    path = tmp_path / "corrupt.npz"
    path.write_bytes(bytes(data))
    try:
        Solution.load(path)
    except SolutionFormatError as exc:
        assert str(exc).startswith(f"{path}: ")


@pytest.mark.parametrize(
    ("offset", "value", "message"),
    [
        (6, 0x3FF, r"damaged or truncated .npz archive \(NotImplementedError: zip file version"),
        (8, 0x1, r"array mesh/s is damaged or truncated \(RuntimeError: .*encrypted"),
        (10, 99, r"array mesh/s is damaged .*compression method is not supported"),
    ],
)
def test_garbled_zip_directory_fields(baseline_file, tmp_path, offset, value, message):
    """The first central-directory entry's 'version needed', flags (encrypted) and
    compression method garbled: zipfile's NotImplementedError/RuntimeError named."""
    import struct

    data = bytearray(baseline_file.read_bytes())
    struct.pack_into("<H", data, data.find(b"PK\x01\x02") + offset, value)
    path = tmp_path / "garbled.npz"
    path.write_bytes(bytes(data))
    with pytest.raises(SolutionFormatError, match=message):
        Solution.load(path)


def test_stored_baselines_carry_their_track_geometry():
    from f1_marl.drivers.policies import baseline_names

    mesh = load_scenario("default").mesh()
    for name in baseline_names():
        solution = load_baseline(name)
        assert solution.geometry is not None, f"{name}: regenerate with its geometry"
        np.testing.assert_array_equal(solution.geometry["w_right"], mesh.w_right)
        solution.check_mesh()
