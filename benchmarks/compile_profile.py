"""Cold-compile profile of an SPH case's first step (docs/performance.md, "Cold compile").

    rm -rf /tmp/nbc-cold; NUMBA_CACHE_DIR=/tmp/nbc-cold NUMBA_NUM_THREADS=1 \
        python benchmarks/compile_profile.py [configs/quickstart.yaml]

Builds the model (`sph.method.build_model`), runs the first block of one step as
`engine.recording.drive_to_writer` does (= compile_and_first_step_s), then a frame and 20
steps, and prints their wall and CPU times and, from Numba's event API ("numba:compile"), the
exclusive and inclusive compile time of every jitted function with its number of compiled
signatures, and the functions compiled for more than one signature. Run it twice with the
same NUMBA_CACHE_DIR for the cached load. Use a fresh NUMBA_CACHE_DIR: with the default one
the package's caches may be warm (or cleared by cfrpcut/__init__.py).
"""
import collections
import sys
import time
t_start = time.perf_counter()
from numba.core import event as ev  # noqa: E402
rec = ev.RecordingListener()
ev.register("numba:compile", rec)
t0 = time.perf_counter()
from cfrpcut.config.loading import load_case  # noqa: E402
from cfrpcut.engine.driver import run  # noqa: E402
from cfrpcut.sph import step as S  # noqa: E402
from cfrpcut.sph.method import build_model, frame_of  # noqa: E402
t_import = time.perf_counter() - t0
cfg = sys.argv[1] if len(sys.argv) > 1 else "configs/quickstart.yaml"
t0 = time.perf_counter()
model = build_model(load_case(cfg))
t_build = time.perf_counter() - t0
st = model.state
t0 = time.perf_counter()
c0 = time.process_time()
run(st, S.run_block, n_steps=1, block_steps=1)
t_first = time.perf_counter() - t0
c_first = time.process_time() - c0
t0 = time.perf_counter()
frame_of(st)
run(st, S.run_block, n_steps=20)
t_more = time.perf_counter() - t0
print(f"import {t_import:.1f} s, build_model {t_build:.1f} s, first step (compile_and_first_step_s) "
      f"{t_first:.1f} s wall, {c_first:.1f} s CPU; process CPU so far {time.process_time():.1f} s, frame + 20 steps {t_more:.1f} s; total {time.perf_counter()-t_start:.1f} s")
# inclusive / exclusive per (dispatcher, signature)
stack = []
incl = collections.defaultdict(float); excl = collections.defaultdict(float); cnt = collections.Counter()
child = []
for ts, e in rec.buffer:
    d = e.data
    key = (d["dispatcher"].py_func.__module__ + "." + d["dispatcher"].py_func.__qualname__, str(d["args"]))
    if e.is_start:
        stack.append([key, ts, 0.0])
    else:
        k, t1, ch = stack.pop()
        assert k == key
        dur = ts - t1
        incl[k] += dur; excl[k] += dur - ch; cnt[k] += 1
        if stack:
            stack[-1][2] += dur
byname = collections.defaultdict(lambda: [0.0, 0.0, 0])
for k in excl:
    b = byname[k[0]]; b[0] += excl[k]; b[1] += incl[k]; b[2] += 1
tot = sum(excl.values())
print(f"compiled {len(excl)} (function, signature) pairs, {len(byname)} functions, exclusive total {tot:.1f} s")
print(f"{'excl s':>7} {'incl s':>7} {'sigs':>4}  function")
for name, (e_, i_, n_) in sorted(byname.items(), key=lambda kv: -kv[1][0]):
    print(f"{e_:7.2f} {i_:7.2f} {n_:4d}  {name}")
multi = {n: v for n, v in byname.items() if v[2] > 1}
print("functions compiled for more than one signature:")
for k in sorted(excl, key=lambda k: k[0]):
    if k[0] in multi:
        print(f"   {excl[k]:6.2f} s  {k[0]} {k[1][:200]}")
