"""The NLP from one segment: the segment function and its exact derivatives (SX, cse), mapped
over all segments (``Function.map``, CHUNK segments a call, on ``threads`` threads), with the
global gradient, constraint Jacobian and Lagrangian Hessian assembled from the mapped blocks by
constant sparse index maps. Building therefore costs the same on any mesh, and evaluation runs
compiled SX code per segment. No physics here: the segment is ``olap.ocp.transcription``'s.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import native

# segments a native call evaluates (``chunked``): CasADi's map pays its per-call overhead (a
# memory checkout behind a mutex, the arguments' pointers) once for CHUNK segments
CHUNK = 32


@dataclass(frozen=True)
class Assembled:
    """The global NLP: its MX problem {"x", "p", "f", "g"}, the exact derivative Functions
    IPOPT takes (grad_f, jac_g, hess_lag) and the rows' bounds."""

    problem: dict
    derivatives: dict
    lbg: np.ndarray
    ubg: np.ndarray


def segment_functions(seg):
    """SX functions of a segment: objective term, constraint rows, objective gradient,
    constraint Jacobian, Lagrangian Hessian (lower triangle); and the local sparsity
    (row, col) of the Jacobian and of the Hessian's lower triangle."""
    y, d, p, g = seg.y, seg.d, seg.p, seg.g
    sigma = ca.SX.sym("sigma")
    lam = ca.SX.sym("lam", g.numel())
    jac = ca.jacobian(g, y)
    hess = ca.tril(ca.hessian(sigma * seg.obj + ca.dot(lam, g), y)[0])
    cse = {"cse": True}  # IPOPT asks for values with derivatives: one pass computes both
    fns = {
        "f": ca.Function("segment_f", [y, d, p], [seg.obj], cse),
        "g": ca.Function("segment_g", [y, d, p], [g], cse),
        "f_grad": ca.Function("segment_f_grad", [y, d, p], [seg.obj, ca.gradient(seg.obj, y)],
                              cse),
        "g_jac": ca.Function("segment_g_jac", [y, d, p], [g, ca.vertcat(*jac.nonzeros())], cse),
        "hess": ca.Function("segment_hess", [y, d, p, sigma, lam],
                            [ca.vertcat(*hess.nonzeros())], cse),
    }
    return fns, jac.sparsity().get_triplet(), hess.sparsity().get_triplet()


def chunked(fns):
    """Each segment function of ``fns`` over CHUNK consecutive segments, one call (a serial
    ``Function.map`` whose parameters p, and the Hessian's sigma, are shared): named
    "<name>_chunk", inputs and outputs CHUNK columns wide."""
    shared = {"hess": [2, 3]}  # (y, d, p, sigma, lam); the others (y, d, p)
    return {f"{k}_chunk": f.map(f"{f.name()}_x{CHUNK}", "serial", CHUNK, shared.get(k, [2]), [])
            for k, f in fns.items()}


def assemble(seg, local, data, nx, threads=1, compiled=False) -> Assembled:
    """The global NLP of ``seg`` mapped over the segments: ``local`` (nseg, ny), where each
    segment's local variables live in x (``Layout.local``); ``data`` (len(DATA), nseg) DM, the
    segments' data; nx the number of variables; ``threads``: of the map (default serial, as
    the NLP's ``olap.ocp.nlp.MAP_THREADS``). ``compiled``: every segment function IPOPT
    calls (objective, rows, objective gradient, constraint Jacobian, Lagrangian Hessian) as
    native code (``olap.ocp.native``; Spa 2 m, LMP3: compiling f and g too cut a solve's
    instructions by 3.0 % on the fixed line and 2.3 % on the free line, callgrind; the same
    iterations and laps)."""
    fns, jac_triplet, hess_triplet = segment_functions(seg)
    fns.update(chunked(fns))
    if compiled:
        fns = native.functions(fns)
    nseg, ny = local.shape
    ng = seg.g.numel()
    X = ca.MX.sym("x", nx)
    P = ca.MX.sym("p", seg.p.numel())
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", ng * nseg)
    Y = ca.reshape(X[local.ravel().tolist()], ny, nseg)

    def mapped(name, *args):
        """The segment function over all segments, on ``threads`` cores: CHUNK segments a call
        (``chunked``), the last nseg % CHUNK one by one; the outputs side by side as one
        segment a column. ``args``: (rows, nseg) matrices, or one column for all (p, sigma)."""
        q, r = divmod(nseg, CHUNK)
        parts = []
        for fn, count, cols in ((fns[f"{name}_chunk"], q, slice(0, q * CHUNK)),
                                (fns[name], r, slice(q * CHUNK, nseg))):
            if count:
                many = (fn.map(count, "thread", threads) if threads > 1
                        else fn.map(count, "serial"))
                parts.append(many.call([a[:, cols] if a.size2() == nseg else a for a in args]))
        outs = [ca.horzcat(*column) for column in zip(*parts)]
        return outs[0] if len(outs) == 1 else outs

    f_seg, grad_seg = mapped("f_grad", Y, data, P)
    g_seg, jac_seg = mapped("g_jac", Y, data, P)
    hess_seg = mapped("hess", Y, data, P, lam_f, ca.reshape(lam_g, ng, nseg))
    derivatives = {
        "grad_f": ca.Function("grad_f", [X, P], [ca.sum2(f_seg), _gradient(grad_seg, local, nx)],
                              ["x", "p"], ["f", "grad_f_x"]),
        "jac_g": ca.Function("jac_g", [X, P],
                             [ca.vec(g_seg), _jacobian(jac_seg, jac_triplet, local, ng, nx)],
                             ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function("hess_lag", [X, P, lam_f, lam_g],
                                [_hessian(hess_seg, hess_triplet, local, nx)],
                                ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
    }
    problem = {"x": X, "p": P, "f": ca.sum2(mapped("f", Y, data, P)),
               "g": ca.vec(mapped("g", Y, data, P))}
    return Assembled(problem=problem, derivatives=derivatives,
                     lbg=np.tile(seg.bounds[:, 0], nseg), ubg=np.tile(seg.bounds[:, 1], nseg))


def _gradient(grad_seg, local, nx):
    """The objective's gradient in x: the segment gradients (ny, nseg) summed onto x."""
    return _sum_into(ca.vec(grad_seg), local.ravel(), nx)


def _jacobian(jac_seg, triplet, local, ng, nx):
    """The constraint Jacobian (ng nseg, nx): every block entry (its local sparsity
    ``triplet``) has its own place (``_sum_into`` is then one gather); only the CCS order
    differs."""
    nseg = local.shape[0]
    jr, jc = (np.asarray(t) for t in triplet)
    rows = (np.arange(nseg)[:, None] * ng + jr[None, :]).ravel()
    sp, idx = _unique_entries(ng * nseg, nx, rows, local[:, jc].ravel())
    return ca.MX(sp, _sum_into(ca.vec(jac_seg), idx, sp.nnz()))


def _hessian(hess_seg, triplet, local, nx):
    """The Lagrangian Hessian's upper triangle for IPOPT: the blocks (their lower triangles,
    ``triplet``) overlap on shared nodes, so their entries are summed into its nonzeros."""
    hr, hc = (np.asarray(t) for t in triplet)
    gi, gj = local[:, hr].ravel(), local[:, hc].ravel()
    sp, idx = _unique_entries(nx, nx, np.minimum(gi, gj), np.maximum(gi, gj))
    return ca.MX(sp, _sum_into(ca.vec(hess_seg), idx, sp.nnz()))


def _sum_into(values, idx, n):
    """out (n,) MX with out[p] the sum of values[e] over the entries e with idx[e] = p (every p
    has one): a few gathers added, one per contribution a target can have (two where
    segments share a node; one, a permutation, where none do), the targets with fewer taking
    an appended zero. The same sums in the same order as a 0/1 matrix product (bit for bit:
    x + 0 = x), without the matrix (Spa 2 m, callgrind: 0.3-0.5 % of a solve's
    instructions)."""
    idx = np.asarray(idx)
    counts = np.bincount(idx, minlength=n)
    order = np.argsort(idx, kind="stable")  # each target's entries, in increasing e
    if counts.min() == counts.max() == 1:
        return values[order.tolist()]
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    padded = ca.vertcat(values, ca.MX(ca.DM.zeros(1)))
    zero = len(idx)  # the appended zero
    out = None
    for k in range(int(counts.max())):
        pick = np.where(counts > k, order[np.minimum(first + k, zero - 1)], zero)
        term = padded[pick.tolist()]
        out = term if out is None else out + term
    return out


def _unique_entries(nrow, ncol, rows, cols):
    """Sparsity of the distinct (row, col) pairs and, for each input entry, the index of its
    nonzero (in CasADi's column-major order)."""
    key = cols.astype(np.int64) * nrow + rows
    uniq, inverse = np.unique(key, return_inverse=True)
    r, c = uniq % nrow, uniq // nrow
    colptr = np.searchsorted(c, np.arange(ncol + 1))
    return ca.Sparsity(nrow, ncol, colptr.tolist(), r.tolist()), inverse
