"""The Python module with an mpi4py communicator (issue 19), run under mpirun by ctest -L mpi
(python/CMakeLists.txt, at 2 and 3 ranks): a distributed Renderer draws the single-process
image (rank 0 gets it, the others None), across camera, level and mode changes; stores open on
every rank; a split communicator draws alone; a rank that fails or disagrees makes every rank
raise, naming it, and the renderer goes on afterwards. Exits non-zero on the first failed check, on every rank."""
import os
import sys
import tempfile

import faulthandler
import numpy as np
faulthandler.dump_traceback_later(240, exit=True)  # a hang: tracebacks, not a silent timeout
from mpi4py import MPI

import volstream

comm = MPI.COMM_WORLD
rank, size = comm.Get_rank(), comm.Get_size()


def check(cond, what):
    ok = comm.allreduce(1 if cond else 0, op=MPI.MIN)
    if not ok:
        if not cond:
            print(f"rank {rank}: FAILED: {what}", file=sys.stderr, flush=True)
        comm.Barrier()
        sys.exit(1)


def raises_everywhere(fn, words):
    """fn() raises volstream.Error on every rank, its message naming every one of `words`."""
    try:
        fn()
        got = None
    except volstream.Error as e:
        got = str(e)
    check(got is not None and all(w in got for w in words), f"expected an error with {words}, got {got!r}")


def rmse(a, b):
    return float(np.sqrt(((a.astype(np.float64) - b) ** 2).mean()))


tmp = comm.bcast(tempfile.mkdtemp(prefix="vs-mpi-py-") if rank == 0 else None)
store = os.path.join(tmp, "v.hybon")
if rank == 0:
    z, y, x = np.meshgrid(*[np.linspace(0, 1, n) for n in (40, 48, 56)], indexing="ij")
    v = np.exp(-((x - 0.45) ** 2 + (y - 0.5) ** 2 + (z - 0.55) ** 2) / 0.06)
    v += 0.05 * np.sin(23 * x) * np.cos(17 * y)
    volstream.hybon.build(v.astype(np.float32), store, brick=8)
comm.Barrier()

h = volstream.hybon.open(store, comm=comm)
check(h.dims == (56, 48, 40), "hybon.open on every rank")
raises_everywhere(lambda: volstream.hybon.open(store if rank != size - 1 else store + ".missing",
                                               comm=comm),
                  [f"rank {size - 1}"])

scene = {"data": store, "image": {"width": 64, "height": 48, "background": [0.1, 0.1, 0.2, 1]},
         "transfer_function": {"points": [[0.0, 0, 0, 1, 0], [0.4, 0, 1, 0, 0.05],
                                          [1.0, 1, 0, 0, 0.4]]},
         "isosurfaces": [{"value": 0.6, "color": [1, 1, 1, 0.4]}],
         "level": 0, "distribution": "gaussian"}
single = volstream.Renderer(scene)
dist = volstream.Renderer(scene, comm=comm)
eye = single.camera["eye"]
for step, change in enumerate([{}, {"eye": [eye[0] + 30, eye[1] - 10, eye[2]]}, {"level": 1}]):
    if "level" in change:
        single.set_level(change["level"])
        dist.set_level(change["level"])
    else:
        single.set_camera(**change)
        dist.set_camera(**change)
    want = single.render()
    got = dist.render()
    # Every check is collective: each rank passes its own verdict.
    if rank == 0:
        err = rmse(got, want) if got is not None else float("inf")
        check(err < 1e-3, f"frame {step}: distributed image equals one process' (RMSE {err})")
    else:
        check(got is None, f"frame {step}: ranks other than 0 get None")
    mpi = dist.stats.get("mpi", {})
    check(mpi.get("ranks") == size and len(mpi.get("rank_render_ms", [])) == size,
          f"frame {step}: stats name every rank")

# Premultiplied pixels too, and prefetch_view of the next view (each rank its own bricks).
p = dist.prefetch_view(eye=[eye[0] - 20, eye[1], eye[2]])
check(p["bricks"] >= 0 and p["refused"] == 0, "prefetch_view on a distributed renderer")
want = single.render(premultiplied=True)
got = dist.render(premultiplied=True)
check(rank != 0 or rmse(got, want) < 1e-3, "premultiplied")

# A rank whose camera differs: every rank refuses the frame, naming it; then it goes on.
if rank == size - 1:
    dist.set_camera(eye=[eye[0], eye[1] + 5, eye[2]])
raises_everywhere(dist.render, [f"rank {size - 1}", "another scene"])
dist.set_camera(eye=single.camera["eye"])
got = dist.render()
want = single.render()
check(rank != 0 or rmse(got, want) < 1e-3, "the frame after a refused one")

# The application's own communicator: the world split in two halves, each drawing alone.
sub = comm.Split(rank % 2, rank)
half = volstream.Renderer(scene, comm=sub)
half.set_level(1)
half.set_camera(eye=single.camera["eye"])
got = half.render()
want = single.render()
check(got is None if sub.Get_rank() != 0 else rmse(got, want) < 1e-3,
      "a renderer on a split communicator")
check(half.stats["mpi"]["ranks"] == sub.Get_size(), "the split communicator's rank count")

# A scene that does not parse on one rank: every rank raises, naming it (none waits forever).
bad = dict(scene, **({"no_such_key": 1} if rank == size - 1 else {}))
raises_everywhere(lambda: volstream.Renderer(bad, comm=comm), [f"rank {size - 1}", "no_such_key"])

# An automatic level cannot be distributed (ranks could choose differently).
auto = dict(scene, level={"auto": True, "budget_ms": 50})
a = volstream.Renderer(auto, comm=comm)
raises_everywhere(a.render, ["fixed level"])
if rank == 0:
    print(f"mpi_render_check: ok on {size} ranks", flush=True)
comm.Barrier()
