"""The 3D rod's terms (docs/model3d.md), each a factory ``make_*(c, rot)`` of ``wp.func``s in one
variant's module: the link drag (``drag``), the joint moments of bending and twist with the clamp
(``elastic``), and the ends' couple and held twist (``ends``).  Each gives its contribution to the
residual and the Jacobian blocks of that contribution, which the dense matrix (``rod3d``) and the
chain elimination (``solvers.chain3d``) both use."""
