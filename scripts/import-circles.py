#!/usr/bin/env python3
"""Fails when a file of a crate imports (by any `crate::` or `super::` path outside its test
module) a file that imports it back, directly or round a longer circle (README's
Architecture rule). Usage: import-circles.py SRC_DIR...  (scripts/test.sh runs it)."""
import pathlib, re, sys
def files_of(src):
    out = {}
    for p in src.rglob("*.rs"):
        rel = p.relative_to(src).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "mod": parts = parts[:-1]
        if parts == ["lib"] or parts == ["main"]: parts = []
        out[tuple(parts)] = p
    return out
def strip_tests(text):
    m = re.search(r"#\[cfg\(test\)\]\s*mod tests\s*\{", text)
    return text[:m.start()] if m else text
failed = False
for src in sys.argv[1:]:
    src = pathlib.Path(src)
    mods = files_of(src)
    graph = {k: set() for k in mods}
    for k, p in mods.items():
        if k and k[-1] == "tests": continue
        text = strip_tests(p.read_text())
        for m in re.finditer(r"\bcrate::([a-z_][a-z_0-9]*(?:::[a-z_][a-z_0-9]*)*)", text):
            segs = m.group(1).split("::")
            for n in range(len(segs), 0, -1):
                if tuple(segs[:n]) in mods:
                    t = tuple(segs[:n]); break
            else: continue
            if t != k and not (len(k) > len(t) and k[:len(t)] == t):
                graph[k].add(t)
        for m in re.finditer(r"\bsuper::([a-z_][a-z_0-9]*)", text):
            parent = k[:-1] if p.name != "mod.rs" else k[:-1]
            t = parent + (m.group(1),)
            if t in mods and t != k: graph[k].add(t)
            elif parent in mods and parent != k and not (k[:len(parent)] == parent): graph[k].add(parent)
    # cycles between files: SCCs
    idx, low, st, on, out, c = {}, {}, [], set(), [], [0]
    sys.setrecursionlimit(10000)
    def sc(v):
        idx[v] = low[v] = c[0]; c[0] += 1; st.append(v); on.add(v)
        for w in graph[v]:
            if w not in idx: sc(w); low[v] = min(low[v], low[w])
            elif w in on: low[v] = min(low[v], idx[w])
        if low[v] == idx[v]:
            comp = []
            while True:
                w = st.pop(); on.discard(w); comp.append(w)
                if w == v: break
            if len(comp) > 1: out.append(comp)
    for v in graph:
        if v not in idx: sc(v)
    names = [" <-> ".join(sorted("::".join(x) or "lib" for x in comp)) for comp in out]
    print(f"{src}: {'import circles: ' + '; '.join(names) if names else 'no import circle'}")
    failed = failed or bool(names)
sys.exit(1 if failed else 0)
