"""The results-folder writers (hybrid.results): never overwrite, nothing half-written under a
final name, exact CSV round trips with SI units in the header, checkpointable recorder
buffers, VTU/PVD snapshots read back by meshio, and plots whose pores and automata land
where the shapes and positions put them."""
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from mca.errors import InputError
from mca.shapes import Box, Cone, Cylinder, Periodic, Sphere
from hybrid.results import (SeriesBuffer, SnapshotSeries, atomic_write, outlines,
                            plot_sample, plot_series, read_header, read_series,
                            results_folder, von_mises, mean_stress, write_series)

NM = 1e-9


# --- folder -------------------------------------------------------------------------------

def test_results_folder_is_never_reused_when_not_empty(tmp_path):
    base = tmp_path / "runs" / "tribo"
    assert results_folder(base) == base and base.is_dir()
    assert results_folder(base) == base            # empty: still free
    (base / "summary.json").write_text("{}")
    first = results_folder(base)
    assert first == tmp_path / "runs" / "tribo-1" and first.is_dir()
    (first / "x").write_text("")
    assert results_folder(base) == tmp_path / "runs" / "tribo-2"
    with pytest.raises(InputError, match="tribo: the results folder exists"):
        results_folder(base, numbered=False)
    (tmp_path / "afile").write_text("")
    assert results_folder(tmp_path / "afile") == tmp_path / "afile-1"


def test_atomic_write_interrupted_leaves_no_file(tmp_path):
    target = tmp_path / "series.csv"

    def half_written(tmp):
        tmp.write_text("t_s,friction_force_N\n0,1\n")
        assert not target.exists()                  # not visible under its name yet
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(target, half_written)
    assert list(tmp_path.iterdir()) == []          # neither the result nor the temporary


def test_atomic_write_refuses_to_overwrite(tmp_path):
    target = tmp_path / "a.txt"
    atomic_write(target, lambda tmp: tmp.write_text("first"))
    with pytest.raises(InputError, match="a.txt: exists already"):
        atomic_write(target, lambda tmp: tmp.write_text("second"))

    def racing(tmp):                               # another writer takes the name meanwhile
        tmp.write_text("mine")
        (tmp_path / "b.txt").write_text("theirs")

    with pytest.raises(InputError, match="b.txt: exists already"):
        atomic_write(tmp_path / "b.txt", racing)
    assert (tmp_path / "b.txt").read_text() == "theirs" and target.read_text() == "first"
    atomic_write(target, lambda tmp: tmp.write_text("second"), overwrite=True)
    assert target.read_text() == "second"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]


# --- series -------------------------------------------------------------------------------

def test_series_round_trip_is_exact_with_units_in_header(tmp_path):
    rng = np.random.default_rng(1)
    t = np.arange(50) * 1.7e-14
    force = rng.normal(size=50) * 10.0 ** rng.integers(-30, 30, size=50)
    path = write_series(tmp_path / "f.csv",
                        [("t", "s", t), ("friction_force", "N", force), ("speed", "m/s", -t)])
    assert path.read_text().splitlines()[0] == "t_s,friction_force_N,speed_m/s"
    back = read_series(path)
    assert list(back) == ["t", "friction_force", "speed"]
    assert np.array_equal(back["t"], t) and np.array_equal(back["friction_force"], force)
    assert np.array_equal(back["speed"], -t)
    assert read_header(path) == [("t", "s"), ("friction_force", "N"), ("speed", "m/s")]
    with pytest.raises(InputError, match="f.csv: exists already"):
        write_series(path, [("t", "s", t)])
    empty = read_series(write_series(tmp_path / "e.csv", [("t", "s", []), ("E", "J", [])]))
    assert empty["t"].shape == (0,) and empty["E"].shape == (0,)


@pytest.mark.parametrize("columns, match", [
    ([("t", "ns", [0.0])], "unit 'ns'"),             # SI without prefixes
    ([("t,x", "s", [0.0])], "column name"),
    ([("t", "s", [0.0]), ("F", "N", [0.0, 1.0])], "same length"),
    ([("t", "s", [0.0]), ("t", "s", [1.0])], "duplicate"),
])
def test_series_bad_columns_are_refused(tmp_path, columns, match):
    with pytest.raises(InputError, match=match):
        write_series(tmp_path / "bad.csv", columns)
    assert not (tmp_path / "bad.csv").exists()


def test_series_buffer_grows_and_resumes_bit_identically(tmp_path):
    rows = np.random.default_rng(2).normal(size=(2500, 3))
    cols = [("t", "s"), ("friction_force", "N"), ("normal_force", "N")]
    full = SeriesBuffer(cols, capacity=1000)
    for r in rows:
        full.append(r)
    assert len(full) == 2500
    arrays = full.as_arrays()
    assert all(np.array_equal(arrays[name], rows[:, j]) for j, (name, _) in enumerate(cols))

    part = SeriesBuffer(cols, capacity=1000)
    for r in rows[:1234]:
        part.append(r)
    state = part.state()
    assert all(isinstance(v, np.ndarray) for v in state.values())
    np.savez(tmp_path / "ckpt.npz", **state)
    with np.load(tmp_path / "ckpt.npz", allow_pickle=False) as saved:
        resumed = SeriesBuffer.from_state(dict(saved))
    for r in rows[1234:]:
        resumed.append(r)
    assert resumed.columns == full.columns
    for name in arrays:
        assert resumed.as_arrays()[name].tobytes() == arrays[name].tobytes()
    back = read_series(resumed.write(tmp_path / "series.csv"))
    assert np.array_equal(back["normal_force"], rows[:, 2])
    with pytest.raises(InputError, match="expected 3 values"):
        full.append([1.0, 2.0])


# --- snapshots ----------------------------------------------------------------------------

def test_von_mises_and_mean_stress_match_their_formulas():
    s, tau, p = 3.0e8, 1.0e8, -2.0e8
    uniaxial = np.diag([s, 0.0, 0.0])
    shear = np.array([[0, tau, 0], [tau, 0, 0], [0, 0, 0]])
    one_sided = np.array([[0, 2 * tau, 0], [0, 0, 0], [0, 0, 0]])   # σ_xy = 2τ, σ_yx = 0
    skew = np.array([[0, tau, 0], [-tau, 0, 0], [0, 0, 0]])
    sigma = np.stack([uniaxial, shear, p * np.eye(3), one_sided, skew])
    # |σ|, √3 τ, 0, √3 τ of the symmetric part, 0 for a pure rotation part
    assert np.allclose(von_mises(sigma), [s, np.sqrt(3) * tau, 0, np.sqrt(3) * tau, 0],
                       rtol=1e-14, atol=1e-6)
    assert np.allclose(mean_stress(sigma), [s / 3, 0, p, 0, 0], rtol=1e-14, atol=1e-6)


def _von_mises_principal(sigma):
    """√(((s1−s2)² + (s2−s3)² + (s3−s1)²)/2) of the principal stresses of sym σ."""
    e = np.linalg.eigvalsh(0.5 * (sigma + np.swapaxes(sigma, 1, 2)))
    return np.sqrt(0.5 * ((e[:, 0] - e[:, 1]) ** 2 + (e[:, 1] - e[:, 2]) ** 2
                          + (e[:, 2] - e[:, 0]) ** 2))


def test_snapshot_series_reads_back_in_meshio_and_pvd(tmp_path):
    import meshio

    rng = np.random.default_rng(3)
    n = 40
    series = SnapshotSeries(tmp_path, "automata")
    frames = []
    for k, t in enumerate([0.0, 2.5e-12]):
        frame = {"pos": rng.uniform(0, 10 * NM, size=(n, 3)),
                 "stress": rng.normal(size=(n, 3, 3)) * 1e8,
                 "velocity": rng.normal(size=(n, 3)),
                 "body_id": rng.integers(0, 3, size=n),
                 "broken_bonds": rng.integers(0, 2, size=n).astype(bool)}
        frames.append((t, frame))
        path = series.write(frame["pos"], {name: v for name, v in frame.items() if name != "pos"}, t)
        assert path.name == f"automata_{k:04d}.vtu"
        pvd = ET.parse(tmp_path / "automata.pvd").getroot()   # updated after each write
        assert pvd.get("type") == "Collection"
        entries = pvd.find("Collection").findall("DataSet")
        assert [(float(e.get("timestep")), e.get("file")) for e in entries] == \
            [(ft, f"automata_{j:04d}.vtu") for j, (ft, _) in enumerate(frames)]

    for k, (t, frame) in enumerate(frames):
        mesh = meshio.read(tmp_path / f"automata_{k:04d}.vtu")
        assert np.array_equal(mesh.points, frame["pos"])
        assert np.array_equal(mesh.cells_dict["vertex"].ravel(), np.arange(n))
        pd = mesh.point_data
        assert pd["stress"].shape == (n, 9)
        assert np.array_equal(pd["stress"].reshape(n, 3, 3), frame["stress"])   # row-major
        assert np.allclose(pd["stress_von_mises"], _von_mises_principal(frame["stress"]),
                           rtol=1e-12)
        assert np.allclose(pd["stress_mean"], np.trace(frame["stress"], axis1=1, axis2=2) / 3,
                           rtol=1e-12, atol=1e-4)
        assert np.array_equal(pd["velocity"], frame["velocity"])
        assert np.array_equal(pd["body_id"], frame["body_id"])
        assert np.array_equal(pd["broken_bonds"], frame["broken_bonds"].astype(np.uint8))
        assert mesh.field_data["TimeValue"].tolist() == [t]

    with pytest.raises(InputError, match="times must increase"):
        series.write(frames[0][1]["pos"], {}, 2.5e-12)
    with pytest.raises(InputError, match="automata.pvd: exists already"):
        SnapshotSeries(tmp_path, "automata")
    with pytest.raises(InputError, match=r"must have shape \(40,\)"):
        series.write(frames[0][1]["pos"], {"stress": np.zeros((n, 6))}, 1e-11)


def test_snapshot_series_resumes_from_its_checkpoint_state(tmp_path):
    pos = np.zeros((2, 3))
    pos[1, 0] = NM
    series = SnapshotSeries(tmp_path, "automata")
    other = SnapshotSeries(tmp_path, "tip")
    for t in (0.0, 1e-12):
        series.write(pos, {}, t)
        other.write(pos, {}, t)
    checkpoint = series.state()
    series.write(pos, {}, 2e-12)                   # written after the checkpoint, then killed
    resumed = SnapshotSeries.from_state(tmp_path, "automata", checkpoint)
    assert not (tmp_path / "automata_0002.vtu").exists()
    assert (tmp_path / "tip_0001.vtu").exists()      # other series untouched
    resumed.write(pos, {}, 2e-12)
    entries = ET.parse(tmp_path / "automata.pvd").getroot().find("Collection")
    assert [float(e.get("timestep")) for e in entries] == [0.0, 1e-12, 2e-12]


# --- outlines and plots -------------------------------------------------------------------

def test_outlines_of_primitives_match_their_sections():
    r, dy = 4 * NM, 2.5 * NM
    (circle,) = outlines(Sphere((10 * NM, 5 * NM, 3 * NM), r), "xz", 5 * NM + dy)
    assert np.allclose(np.hypot(circle[:, 0] - 10 * NM, circle[:, 1] - 3 * NM),
                       np.sqrt(r * r - dy * dy), rtol=1e-12)
    assert outlines(Sphere((0, 0, 0), r), "xz", r * 1.01) == []
    (disk,) = outlines(Cylinder((0, 0, 0), (0, 1, 0), r, 10 * NM), "xz", 3 * NM)
    assert np.allclose(np.hypot(disk[:, 0], disk[:, 1]), r, rtol=1e-12)
    (rect,) = outlines(Cylinder((0, 0, 0), (1, 0, 0), r, 10 * NM), "xz", dy)
    half = np.sqrt(r * r - dy * dy)
    assert np.allclose([rect.min(axis=0), rect.max(axis=0)], [[0, -half], [10 * NM, half]],
                       rtol=1e-12, atol=1e-24)
    # a cone along z cut at height t: R(t) = 6 − (6 − 2)·t/8 nm
    (cut,) = outlines(Cone((0, 0, 0), (0, 0, 1), 6 * NM, 8 * NM, 2 * NM), "xy", 2 * NM)
    assert np.allclose(np.hypot(cut[:, 0], cut[:, 1]), 5 * NM, rtol=1e-12)


def test_periodic_outlines_are_clipped_to_within():
    pore = Box((-2 * NM, 4 * NM, 5 * NM), (2 * NM, 6 * NM, 8 * NM))
    coating = Box((0, 0, 0), (25 * NM, 10 * NM, 10 * NM))
    rows = Periodic(pore, (10 * NM, 0, 0), within=coating)
    got = sorted((p[:, 0].min(), p[:, 0].max()) for p in outlines(rows, "xy"))
    # copies k = 0, 1, 2 meet the coating (x 0..25 nm); k = 0 is cut at x = 0
    assert np.allclose(got, [(0, 2 * NM), (8 * NM, 12 * NM), (18 * NM, 22 * NM)],
                       rtol=1e-12, atol=1e-24)
    assert outlines(rows, "xz", 11 * NM) == []       # the section misses the coating


def test_sampled_outline_of_a_difference_has_its_area():
    box = Box((0, 0, 0), (20 * NM, 10 * NM, 10 * NM))
    hole = Sphere((10 * NM, 5 * NM, 5 * NM), 3 * NM)
    (line,) = [p for p in outlines(box - hole, "xz", 5 * NM) if len(p) > 4][:1]
    x, z = line[:, 0], line[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(z, 1)) - np.dot(z, np.roll(x, 1)))
    # outer contour only: the box 20 x 10 nm², to about one grid cell (0.13 nm) per side
    assert abs(area - 200 * NM * NM) < 2 * 30 * NM * 0.13 * NM
    polys = outlines(box - hole, "xz", 5 * NM)
    assert len(polys) == 2                          # the box and the hole's circle


def _lattice(d, nx, ny, nz):
    g = np.meshgrid(np.arange(nx) * d, np.arange(ny) * d, np.arange(nz) * d, indexing="ij")
    return np.column_stack([a.ravel() for a in g])


def _near_border(shape_px, rect_px, width):
    """Mask of pixels within ``width`` of the border of the rectangle ``rect_px``."""
    rows, cols = np.mgrid[: shape_px[0], : shape_px[1]]
    (c0, r1), (c1, r0) = rect_px
    outer = (cols >= c0 - width) & (cols <= c1 + width) & (rows >= r0 - width) & (rows <= r1 + width)
    inner = (cols > c0 + width) & (cols < c1 - width) & (rows > r0 + width) & (rows < r1 - width)
    return outer & ~inner


def _edge_coverage(changed, rect_px, width):
    """Least fraction, over the 4 edges of ``rect_px``, of the edge's pixels that have a
    changed pixel within ``width`` across the edge."""
    (c0, r1), (c1, r0) = np.round(rect_px).astype(int)
    w = width
    edges = [changed[r0 - w: r0 + w + 1, c0: c1 + 1].any(axis=0),
             changed[r1 - w: r1 + w + 1, c0: c1 + 1].any(axis=0),
             changed[r0: r1 + 1, c0 - w: c0 + w + 1].any(axis=1),
             changed[r0: r1 + 1, c1 - w: c1 + w + 1].any(axis=1)]
    return min(e.mean() for e in edges)


def test_plot_sample_draws_periodic_pores_where_the_shapes_are(tmp_path):
    from matplotlib.image import imread

    d = 2 * NM
    pos = _lattice(d, 30, 20, 10)                   # x 0..58, y 0..38 (section y = 19), z 0..18 nm
    base = Box((4 * NM, 14 * NM, 6 * NM), (12 * NM, 24 * NM, 12 * NM))
    pores = Periodic(base, (18 * NM, 12 * NM, 0.0), count=(3, 2, 1))
    keep = ~pores.contains(pos)
    pos = pos[keep]
    body = (pos[:, 2] > 13 * NM).astype(int)
    expected = [((4 + 18 * i) * NM, (12 + 18 * i) * NM) for i in range(3)]   # x ranges

    track = ((10 * NM, 19 * NM, 22 * NM), (40 * NM, 19 * NM, 22 * NM))   # above the sample
    fig = plot_sample(tmp_path / "pores.png", pos, body, ["substrate", "coating"], pores=[pores],
                      track=track)
    plot_sample(tmp_path / "plain.png", pos, body, ["substrate", "coating"], track=track)
    # only the row k_y = 0 (y 14..24 nm) meets the section y = 19 nm; the top view has both
    side = sorted((p[:, 0].min(), p[:, 0].max(), p[:, 1].min(), p[:, 1].max()) for p in fig.side)
    assert np.allclose(side, [(x0, x1, 6 * NM, 12 * NM) for x0, x1 in expected], rtol=1e-12)
    top = sorted((p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()) for p in fig.top)
    assert np.allclose(top, sorted((x0, (14 + 12 * j) * NM, x1, (24 + 12 * j) * NM)
                                   for x0, x1 in expected for j in range(2)), rtol=1e-12)

    img, ref = imread(tmp_path / "pores.png")[..., :3], imread(tmp_path / "plain.png")[..., :3]
    # measured: 331 kB, pixel std 0.33 (white, blue, orange, black); a blank page has 0
    assert img.shape == ref.shape and (tmp_path / "pores.png").stat().st_size > 110_000
    assert img.std() > 0.2
    diff = np.abs(img - ref).max(axis=2) > 0.05
    panel = fig.panels["side"]
    left, top_row, right, bottom = (int(round(v)) for v in panel.box_px)
    in_panel = np.zeros_like(diff)
    in_panel[top_row + 3: bottom - 3, left + 3: right - 3] = True
    # the track arrow is red at its midpoint
    mid = panel.to_pixels([[25 * NM, 22 * NM]])[0]
    assert np.allclose(img[int(round(mid[1])), int(round(mid[0]))], (1, 0, 0), atol=0.15)
    bands = np.zeros_like(diff)
    for x0, x1 in expected:
        rect = panel.to_pixels([[x0, 6 * NM], [x1, 12 * NM]])
        band = _near_border(diff.shape, rect, 3)
        bands |= band
        assert _edge_coverage(diff, rect, 3) > 0.95     # measured 1.0: drawn all around
        # inside the pore the section holds no automata (those of other y are not drawn)
        centre = panel.to_pixels([[(x0 + x1) / 2, 9 * NM]])[0].round().astype(int)
        assert np.allclose(img[centre[1], centre[0]], 1.0)
    # the pores are the only change in the side panel
    stray = diff & in_panel & ~bands
    assert stray.sum() == 0
    # automata keep their body colour: automata at (30, 2) nm (substrate) and (30, 16) nm (coating)
    from matplotlib import colormaps
    for xz, k in (((30 * NM, 2 * NM), 0), ((30 * NM, 16 * NM), 1)):
        c = panel.to_pixels([xz])[0].round().astype(int)
        assert np.allclose(img[c[1], c[0]], colormaps["tab10"](k)[:3], atol=0.02)
    with pytest.raises(InputError, match="pores.png: exists already"):
        plot_sample(tmp_path / "pores.png", pos, body, ["substrate", "coating"])


def test_plot_series_png_is_not_blank_and_not_overwritten(tmp_path):
    from matplotlib.image import imread

    t = np.linspace(0.0, 20e-9, 400)
    f = 1e-9 * np.sin(2 * np.pi * t / 5e-9)
    path = plot_series(tmp_path / "friction.png", t, {"friction": f, "normal": 0.5 * f},
                       ylabel="force (N)", marks={"V/d": 5e-9})
    blank = plot_series(tmp_path / "blank.png", t, {"friction": np.full_like(t, np.nan)},
                        ylabel="force (N)")
    img, empty = imread(path)[..., :3], imread(blank)[..., :3]
    # measured: pixel std 0.119 with the curves, 0.092 for the empty axes; 66 kB vs 14 kB
    assert img.std() > 1.15 * empty.std()
    assert path.stat().st_size > 2.5 * blank.stat().st_size
    from matplotlib import colormaps
    blue, orange = (np.array(colormaps["tab10"](k)[:3]) for k in (0, 1))
    count = [(np.abs(im - c).max(axis=2) < 0.05).sum() for im in (img, empty) for c in (blue, orange)]
    # measured: 1399 blue and 740 orange pixels for the curves, 24 and 0 without (legend)
    assert count[0] > 700 and count[1] > 370 and count[2] < 50 and count[3] == 0
    with pytest.raises(InputError, match="friction.png: exists already"):
        plot_series(path, t, {"friction": f}, ylabel="force (N)")
