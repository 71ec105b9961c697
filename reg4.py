import time, numpy as np
from surfanim.studio import build_studio
from surfanim.registration import deform as D
db = build_studio(n_vertices=4000, motions=["walk"])
w = db["walk"]
import sys
T = D.make_template(w.vertices[0], w.faces, D.FitParams(iterations=int(sys.argv[1])))
h=T.height
prev = w.vertices[0]; state = D.rigid_state(T, np.eye(3), np.zeros(3))
for f in range(1, 8):
    c = w.vertices[f].mean(0) - prev.mean(0)
    start = D.NodeState(state.rotation, state.position + c)
    r = D.fit_frame(T, w.vertices[f], w.faces, start)
    err = np.linalg.norm(r.vertices - w.vertices[f], axis=1)
    mv = np.linalg.norm(w.vertices[f]-w.vertices[f-1],axis=1)
    print(f, "err mean %.4f p95 %.4f" % (err.mean(), np.percentile(err,95)), "motion max %.3f" % mv.max(), "bad at y:", np.round(np.percentile(w.vertices[f][err>0.05,1], [5,50,95]),2) if (err>0.05).any() else "-", "x:", np.round(np.percentile(w.vertices[f][err>0.05,0], [5,50,95]),2) if (err>0.05).any() else "")
    state = r.state; prev = r.vertices
bad = err > 0.2
print("bad", bad.sum(), "truth x,y,z median", np.median(w.vertices[7][bad],0).round(2), "registered", np.median(r.vertices[bad],0).round(2), "template", np.median(T.vertices[bad],0).round(2))
