"""One module per physical term of the model (docs/model.md).

Each module has one factory ``make_<term>(ctx, ...)`` returning a namespace of ``wp.func``s: the
term's contribution to the residual of the step equations (generalised torques conjugate to the
segment angles theta_k, units E_b / L) and to their Jacobian.  ``newton.py`` and the solvers
compose them with ``wp.static`` loops over the terms the builder chose (``builder.build``):

    drag        RFT drag of rigid segments: R(theta) omega + R_x u_1 and its derivatives
    elasticity  bending torques alpha_j / h and their stiffness (always on)
    clamp       proximal clamping torque -C theta_1 (effect "clamp")
    drive       end speeds (protocols) and the end constraint, driven or free ends
    flow        background linear flow u = G x: drag on the relative velocity (effect "background flow")
    thermal     Brownian forces with the drag's covariance (effect "thermal noise")
    contact     steric repulsion between distant links (effect "steric contact")
    body        uniform body force per unit length (effect "body force"; a `total` force hook)
"""
