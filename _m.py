import time, numpy as np, sys
from lbcore.analysis import Settings, build_surface
from lbcore.reconstruction import prepare, reconstruction_errors
grid=int(sys.argv[1])
s = Settings(grid=grid, snr_db=80.0)
surf = build_surface(s); ref = build_surface(s.with_changes(snr_db=None))
ks=(5,10,25,50,100,300)
for target in ("coordinates","residual"):
    for basis in ("neumann","dirichlet","boundary"):
        t=time.perf_counter()
        rec = prepare(surf.vertices, surf.faces, basis, target, max(ks))
        for kind in ("position","z"):
            row=[]
            for k in ks:
                e = reconstruction_errors(rec.positions(k), ref.vertices, surf.xy, kind)
                row.append("%.1f/%.1f/%.1f" % (e["rms_um"], e["interior_rms_um"], e["rim_rms_um"]))
            print(target, basis, kind, " ".join(row), "%.1fs"%(time.perf_counter()-t), flush=True)
