"""Test kernels of a 3D variant (``rod3d.build(..., probe=True)``): the residual and the dense
matrix at one state, and every term's value and Jacobian blocks at given inputs (flat arrays), so
that tests can check each block against finite differences of its term."""
import itertools

import warp as wp

# probe_terms: offsets of the inputs and outputs (flat float arrays)
TERM_INPUTS = {"t": 0, "w": 3, "v": 6, "gm": 9, "zeta": 10, "c0": 11, "chart": 12, "qa": 13, "qb": 17,
               "prev": 21, "tr": 24, "q0": 25, "cc": 29}
_SIZES = {"f": 3, "tq": 3, "CF": 9, "CT": 9, "B": 9, "AF": 9, "AT": 9, "m": 3, "phw": 3, "E0": 9, "Em": 9,
          "clamp": 3, "clamp_block": 9, "twist_row": 3}
_ENDS = dict(zip(_SIZES, itertools.accumulate(_SIZES.values())))
TERM_OUTPUTS = {key: (_ENDS[key] - m, m) for key, m in _SIZES.items()}      # name -> (offset, size)
N_INPUTS, N_OUTPUTS = 30, sum(_SIZES.values())
IN = TERM_INPUTS
OUT = {key: off for key, (off, _) in TERM_OUTPUTS.items()}


def make_probes(c, pk, terms):
    """(probe, probe_terms) kernels in the variant's module."""
    S, V3, V4, M33, MOD = c.S, c.V3, c.V4, c.M33, c.MOD
    Scratch3 = pk.Scratch3
    residual, matrix = terms.residual, terms.matrix
    drag, elastic, ends, rot = terms.drag, terms.elastic, terms.ends, terms.rot
    load, own_blocks, velocity_blocks = drag.load, drag.own_blocks, drag.velocity_blocks
    joint_moment, joint_blocks = elastic.joint_moment, elastic.joint_blocks
    clamp_torque, clamp_block, twist_row = elastic.clamp_torque, elastic.clamp_block, ends.twist_row
    tangent = rot.tangent

    @wp.kernel(module=MOD)
    def probe(chart: int, c0: S, u1: S, lam: V3, mu0: S, mun: S, cc: S, em: S, gm: S, zeta: S, tr: S,
              tgt: V3, pq: wp.array2d(dtype=V4), hist: wp.array3d(dtype=V4), sc: Scratch3):
        """Residual and matrix of run 0 at a given state (chart 1: Newton form)."""
        ch = chart == 1
        residual(ch, c0, u1, lam, mu0, mun, cc, em, gm, zeta, tr, tgt, pq, hist, 0, sc, 0)
        matrix(ch, c0, mu0, mun, cc, gm, zeta, tr, pq, sc, 0)

    @wp.func(module=MOD)
    def vec_at(a: wp.array(dtype=S), i: int):
        return V3(a[i], a[i + 1], a[i + 2])

    @wp.func(module=MOD)
    def quat_at(a: wp.array(dtype=S), i: int):
        return V4(a[i], a[i + 1], a[i + 2], a[i + 3])

    @wp.func(module=MOD)
    def put_vec(a: wp.array(dtype=S), i: int, v: V3):
        for j in range(3):
            a[i + j] = v[j]

    @wp.func(module=MOD)
    def put_mat(a: wp.array(dtype=S), i: int, m: M33):
        for j in range(3):
            for l in range(3):
                a[i + 3 * j + l] = m[j, l]

    @wp.kernel(module=MOD)
    def probe_terms(inp: wp.array(dtype=S), out: wp.array(dtype=S)):
        """Every term at the inputs of TERM_INPUTS, into the outputs of TERM_OUTPUTS (matrices row-major)."""
        t = vec_at(inp, wp.static(IN["t"]))
        w = vec_at(inp, wp.static(IN["w"]))
        v = vec_at(inp, wp.static(IN["v"]))
        gm = inp[wp.static(IN["gm"])]
        zeta = inp[wp.static(IN["zeta"])]
        c0 = inp[wp.static(IN["c0"])]
        chart = inp[wp.static(IN["chart"])] != S(0.0)
        qa = quat_at(inp, wp.static(IN["qa"]))
        qb = quat_at(inp, wp.static(IN["qb"]))
        prev = vec_at(inp, wp.static(IN["prev"]))
        tr = inp[wp.static(IN["tr"])]
        q0 = quat_at(inp, wp.static(IN["q0"]))
        cc = inp[wp.static(IN["cc"])]
        f, tq = load(t, w, v, gm, zeta)
        put_vec(out, wp.static(OUT["f"]), f)
        put_vec(out, wp.static(OUT["tq"]), tq)
        CF, CT, B = own_blocks(chart, t, w, v, gm, zeta, c0)
        put_mat(out, wp.static(OUT["CF"]), CF)
        put_mat(out, wp.static(OUT["CT"]), CT)
        put_mat(out, wp.static(OUT["B"]), B)
        AF, AT = velocity_blocks(t, gm)
        put_mat(out, wp.static(OUT["AF"]), AF)
        put_mat(out, wp.static(OUT["AT"]), AT)
        m, phw = joint_moment(qa, qb, prev, tr)
        put_vec(out, wp.static(OUT["m"]), m)
        put_vec(out, wp.static(OUT["phw"]), phw)
        E0, Em = joint_blocks(tangent(qa), phw, tr)
        put_mat(out, wp.static(OUT["E0"]), E0)
        put_mat(out, wp.static(OUT["Em"]), Em)
        put_vec(out, wp.static(OUT["clamp"]), clamp_torque(q0, cc))
        put_mat(out, wp.static(OUT["clamp_block"]), clamp_block(q0, cc))
        put_vec(out, wp.static(OUT["twist_row"]), twist_row(chart, t, w, c0))

    return probe, probe_terms
