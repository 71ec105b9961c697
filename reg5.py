import sys, time, numpy as np
from surfanim.studio import build_studio
from surfanim.registration import deform as D
db = build_studio(n_vertices=4000, motions=["walk"])
w = db["walk"]
T = D.make_template(w.vertices[0], w.faces, D.FitParams(iterations=int(sys.argv[1])))
h=T.height
states = [D.rigid_state(T, np.eye(3), np.zeros(3))]
t0=time.perf_counter()
for f in range(1, int(sys.argv[2])):
    s = states[-1]
    if len(states) > 1:
        pp = states[-2]
        rel = np.einsum("nab,ncb->nac", s.rotation, pp.rotation)  # R_p R_pp^T
        u, _, vt = np.linalg.svd(np.einsum("nab,nbc->nac", rel, s.rotation))
        start = D.NodeState(u @ vt, 2 * s.position - pp.position)
    else:
        start = s
    r = D.fit_frame(T, w.vertices[f], w.faces, start)
    err = np.linalg.norm(r.vertices - w.vertices[f], axis=1)
    print(f, "err mean %.4f p95 %.4f (%.2f %% h)" % (err.mean(), np.percentile(err,95), 100*err.mean()/h), "resid %.4f %.4f" % (r.residual_mean, r.residual_p95))
    states.append(r.state)
print("s/frame", (time.perf_counter()-t0)/(f))
