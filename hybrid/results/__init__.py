"""The results folder of a scene run: what the run loop calls to write its outputs.

Every writer refuses to overwrite an existing file (mca.errors.InputError naming it) and
writes atomically (a hidden temporary name, then one rename), so an interrupted run leaves
complete files or none. All values are SI; plots draw lengths in nm and times in ns.

A run, in the order a run loop would call it::

    from hybrid.results import (results_folder, SeriesBuffer, SnapshotSeries, write_series,
                                plot_sample, plot_series)

    out = results_folder("results/tribo", numbered=True)      # results/tribo-1 if taken
    plot_sample(out / "sample.png", pos, body_id, ["substrate", "coating", "counterbody"],
                pores=[scene_pores], track=((x0, y, z), (x1, y, z)))
    record = SeriesBuffer([("t", "s"), ("friction_force", "N")], capacity=4096)
    snaps = SnapshotSeries(out, "automata")
    ...   record.append((t, f_x));  snaps.write(pos, {"stress": sigma, "body_id": ids}, t)
    ...   checkpoint: np.savez(..., **prefixed(record.state()), **prefixed(snaps.state()))
    ...   resume:     SeriesBuffer.from_state(...), SnapshotSeries.from_state(out, "automata", ...)
    record.write(out / "series.csv")                          # t_s,friction_force_N
    plot_series(out / "friction.png", arrays["t"], {"F_x": arrays["friction_force"]},
                ylabel="friction force (N)")
    # summary.json last (atomic_write): its presence marks a complete run

The FEM field is written by ``fem.output.XDMFSeries`` (dolfinx; see
hybrid.results.snapshots for how).
"""
from hybrid.results.folder import atomic_write, results_folder
from hybrid.results.outlines import outlines
from hybrid.results.plots import plot_sample, plot_series
from hybrid.results.series import SeriesBuffer, read_header, read_series, write_series
from hybrid.results.snapshots import (SnapshotSeries, mean_stress, von_mises,
                                      write_automata)

__all__ = ["atomic_write", "results_folder", "outlines", "plot_sample", "plot_series",
           "SeriesBuffer", "read_header", "read_series", "write_series", "SnapshotSeries",
           "mean_stress", "von_mises", "write_automata"]
