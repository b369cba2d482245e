"""Maintainer script: registers and local-memory frame per thread of the stepping kernels, read from
the sm_90 cubin that Warp's NVRTC compiles (no GPU needed; Warp with its CUDA compiler).

    python tools/kernel_resources.py [--n 30] [--arch 90] [--json OUT.json]

Rows: the 2D CUDA default (the on-chip kernel, float32 solve) and the fused global chain; the 3D
chain's ``advance`` (float64 elimination) and ``advance32`` (float32 elimination, ``solve32``).
The numbers come from the cubin's .nv.info records (EIATTR_REGCOUNT, EIATTR_FRAME_SIZE), as
``cuobjdump --dump-resource-usage`` prints them.  255 registers is the sm_90 maximum: such a kernel
runs one 256-thread block per SM (8 of 64 warps); the frame is per-thread local memory (spills
and local arrays), cached in L1 / L2.  Run it in two checkouts to compare versions.
"""
import argparse
import glob
import json
import re
import struct
import sys
import tempfile
from pathlib import Path

import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))     # this checkout's warp_filament

ATTRS = {0x2F: "registers", 0x11: "frame_bytes"}


def cubin_resources(path: str) -> dict:
    """{function name: {"registers": r, "frame_bytes": f}} from a cubin's .nv.info sections."""
    b = Path(path).read_bytes()
    shoff = struct.unpack_from("<Q", b, 0x28)[0]
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", b, 0x3A)
    secs = [struct.unpack_from("<IIQQQQIIQQ", b, shoff + i * shentsize) for i in range(shnum)]

    def cstr(at):
        return b[at: b.index(b"\0", at)].decode()

    names = [cstr(secs[shstrndx][4] + s[0]) for s in secs]
    symtab = secs[names.index(".symtab")]
    strtab = secs[symtab[6]]
    syms = [cstr(strtab[4] + struct.unpack_from("<I", b, symtab[4] + 24 * i)[0]) for i in range(symtab[5] // 24)]
    out = {}
    for s, name in zip(secs, names):
        off, end = s[4], s[4] + s[5]
        while name.startswith(".nv.info") and off < end:
            fmt, attr = b[off], b[off + 1]
            if fmt == 0x04:                                   # EIFMT_SVAL: u16 size, payload
                size = struct.unpack_from("<H", b, off + 2)[0]
                if attr in ATTRS and size >= 8:
                    sym, val = struct.unpack_from("<II", b, off + 4)
                    out.setdefault(syms[sym], {})[ATTRS[attr]] = val
                off += 4 + size
            else:                                             # EIFMT_HVAL (4 bytes), BVAL (3), NVAL (2)
                off += {0x03: 4, 0x02: 3}.get(fmt, 2)
    return out


def module_resources(kernel, arch: int) -> dict:
    """Resources of one Warp kernel, its module compiled for ``arch``."""
    d = tempfile.mkdtemp()
    wp.compile_aot_module(kernel.module, arch=arch, module_dir=d, use_ptx=False)
    want = re.compile(re.escape(kernel.key) + r"_[0-9a-f]+_cuda_kernel_forward$")
    for f in glob.glob(d + "/**/*.cubin", recursive=True):
        for fn, res in cubin_resources(f).items():
            if want.match(fn) and "registers" in res:
                return res
    return {}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--arch", type=int, default=90)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    from warp_filament.kernels import builder as K2
    from warp_filament.kernels import rod3d as K3

    rows = []
    for name, kw in (("2D on-chip (CUDA default)", dict(fused=True, storage="shared", solve_precision="float32")),
                     ("2D fused global chain", dict(fused=True, storage="global"))):
        rows.append(dict(kernel=name, **module_resources(K2.build(a.n, "float64", **kw).advance, a.arch)))
    k = K3.build(a.n, "float64", solve32=True)
    rows += [dict(kernel="3D chain, float64 elimination", **module_resources(k.advance, a.arch)),
             dict(kernel="3D chain, float32 elimination (solve32)", **module_resources(k.advance32, a.arch))]
    for r in rows:
        print(json.dumps({"n": a.n, "arch": a.arch, **r}))
    if a.json:
        Path(a.json).write_text(json.dumps(dict(n=a.n, arch=a.arch, warp=wp.config.version, rows=rows), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
