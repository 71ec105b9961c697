import time, numpy as np
from surfanim.studio import build_studio
from surfanim.registration import deform as D
import cProfile, pstats
db = build_studio(n_vertices=10000, motions=["walk"])
w = db["walk"]
T = D.make_template(w.vertices[0], w.faces)
h=T.height
prev = w.vertices[0]; state = D.rigid_state(T, np.eye(3), np.zeros(3))
for f in range(1, 25):
    c = w.vertices[f].mean(0) - prev.mean(0)
    start = D.NodeState(state.rotation, state.position + c)
    t0=time.perf_counter()
    r = D.fit_frame(T, w.vertices[f], w.faces, start)
    err = np.linalg.norm(r.vertices - w.vertices[f], axis=1)
    print(f, f"{time.perf_counter()-t0:.2f}s", "err mean %.4f p95 %.4f max %.3f (%% h %.2f)" % (err.mean(), np.percentile(err,95), err.max(), 100*err.mean()/h), "resid %.4f %.4f" % (r.residual_mean, r.residual_p95))
    state = r.state; prev = r.vertices
#cProfile.run("D.fit_frame(T, w.vertices[12], w.faces, state)", "/tmp/prof")
#pstats.Stats("/tmp/prof").sort_stats("cumtime").print_stats(12)
