"""Track the studio walk frame after frame (GN embedded deformation): reg6.py N_VERTICES FRAMES [key=value ...]"""
import sys, time, numpy as np
from surfanim.studio import build_studio
from surfanim.registration import deform as D
nv, nf = int(sys.argv[1]), int(sys.argv[2])
kw = {k: eval(v) for k, v in (a.split("=") for a in sys.argv[3:])}
db = build_studio(n_vertices=nv, motions=["walk"])
w = db["walk"]
t0 = time.perf_counter()
T = D.make_template(w.vertices[0], w.faces, D.FitParams(**kw))
print("template %.2fs nodes %d V %d" % (time.perf_counter() - t0, len(T.nodes), len(T.vertices)))
h = T.height
states = [D.rigid_state(T, np.eye(3), np.zeros(3))]
means, p95s, res = [], [], []
t0 = time.perf_counter()
for f in range(1, nf):
    s = states[-1]
    if len(states) > 1:
        pp = states[-2]
        rel = np.einsum("nab,ncb->nac", s.rotation, pp.rotation)
        u, _, vt = np.linalg.svd(np.einsum("nab,nbc->nac", rel, s.rotation))
        start = D.NodeState(u @ vt, 2 * s.position - pp.position)
    else:
        start = s
    r = D.fit_frame(T, w.vertices[f], w.faces, start)
    err = np.linalg.norm(r.vertices - w.vertices[f], axis=1)
    means.append(err.mean() / h); p95s.append(np.percentile(err, 95) / h); res.append(r.residual_mean)
    if "-q" not in sys.argv[0]:
        print(f, "err mean %.2f%% p95 %.2f%% max %.2f%%" % (100 * means[-1], 100 * p95s[-1], 100 * err.max() / h), "resid %.4f %.4f" % (r.residual_mean, r.residual_p95))
    states.append(r.state)
dt = (time.perf_counter() - t0) / (nf - 1)
k = max(1, len(means) // 5)
print("SUMMARY mean %.2f%% worst-mean %.2f%% p95 mean %.2f%% worst-p95 %.2f%% drift %.2f resid %.2f mm  %.3f s/frame" % (
    100 * np.mean(means), 100 * max(means), 100 * np.mean(p95s), 100 * max(p95s), np.mean(means[-k:]) / np.mean(means[:k]), 1000 * np.mean(res), dt))
