"""The paper's figures and tables.

Drivers (:mod:`.figures`), the curvature-estimator table (:mod:`.accuracy`), the
convergence of the spectrum against the analytic one (:mod:`.convergence`) and the
off-screen page rendering they share (:mod:`.render`). These may use pyvista and
matplotlib; the numerical modules never do.
"""
