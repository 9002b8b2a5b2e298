"""PTX of Warp modules, read for static counts: per forward kernel entry its instructions, integer
divisions and remainders, loads and stores (bench/kernel_instructions.py, tests/test_cuda_compile.py)."""
import re

SKIP = (".reg", ".local", ".shared", ".param", "//", "{", "}")


def entry_bodies(ptx: str) -> dict:
    """{entry name: its body's lines} of the forward entries in a PTX text."""
    out = {}
    for m in re.finditer(r"\.entry\s+(\w+)\(", ptx):
        if "backward" in m.group(1):
            continue
        start = ptx.index("{", m.end())
        depth, i = 0, start
        while True:
            depth += {"{": 1, "}": -1}.get(ptx[i], 0)
            if depth == 0:
                break
            i += 1
        out[m.group(1)] = [ln.strip() for ln in ptx[start:i].splitlines()
                           if ln.strip().endswith(";") and not ln.strip().startswith(SKIP)]
    return out


def opcode(line: str) -> str:
    """The instruction of a PTX line, past a predicate guard: 'div.u64', 'ld.global.f32', ..."""
    parts = line.split()
    return parts[1] if parts[0].startswith("@") else parts[0]


def counts(lines: list) -> dict:
    ops = [opcode(ln) for ln in lines]
    return {"instructions": len(ops),
            "integer_divisions": sum(bool(re.match(r"(div|rem)\.[us]\d+", op)) for op in ops),
            "loads": sum(op.startswith("ld.") for op in ops),
            "stores": sum(op.startswith("st.") for op in ops)}
