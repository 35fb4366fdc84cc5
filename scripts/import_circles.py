#!/usr/bin/env python3
"""Import circles between the modules of Rust crates, read from their `use crate::…`,
`use super::…` and inline `crate::…` paths (test modules and comments left out; a module's
arrows to its own parent or children do not count). Prints each crate's module and arrow
counts and every circle; exits 1 if any crate has one, or if a module of experiments' shared/
imports one outside it. `--edges` also prints every arrow.

    scripts/import_circles.py [--edges] SRC_DIR...
"""
import os
import re
import sys


def modules(root):
    """Module path (tuple) → file, for every .rs file under root."""
    found = {}
    for folder, _, files in os.walk(root):
        for name in files:
            if name.endswith(".rs"):
                path = os.path.join(folder, name)
                parts = os.path.relpath(path, root)[:-3].split(os.sep)
                if parts[-1] in ("mod", "lib", "main"):
                    parts = parts[:-1]
                found[tuple(parts)] = path
    return found


def split_top(text):
    """The comma-separated items of a use group, nested groups kept whole."""
    items, depth, current = [], 0, ""
    for c in text:
        depth += c == "{"
        depth -= c == "}"
        if c == "," and depth == 0:
            items.append(current)
            current = ""
        else:
            current += c
    return [i.strip() for i in items + [current] if i.strip()]


def expand(tree):
    """The paths of a use tree, each a list of segments."""
    tree = tree.strip()
    if tree.startswith("{"):
        return [p for item in split_top(tree[1:-1]) for p in expand(item)]
    head, sep, rest = tree.partition("::")
    if sep:
        return [[head] + p for p in expand(rest)]
    return [[re.split(r"\s+as\s+", tree)[0]]]


def arrows(mods):
    """Module → the set of modules it imports."""
    known = set(mods)
    out = {}
    for mod, path in mods.items():
        text = re.sub(r"//[^\n]*", "", open(path, encoding="utf-8").read())
        text = text.split("#[cfg(test)]")[0]
        paths = []
        for base, tree in re.findall(r"use\s+(crate|super)::([^;]+);", text):
            prefix = [] if base == "crate" else list(mod[:-1])
            paths += [prefix + p for p in expand(tree)]
        paths += [p.split("::") for p in re.findall(r"(?<![\w:])crate::((?:\w+::)*\w+)", text)]
        targets = set()
        for p in paths:
            for n in range(len(p), 0, -1):
                target = tuple(p[:n])
                if target in known:
                    if target != mod[: len(target)] and mod != target[: len(mod)]:
                        targets.add(target)
                    break
        out[mod] = targets
    return out


def circles(edges):
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, found = {}, {}, [], set(), []
    sys.setrecursionlimit(10000)

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(component)

    for v in edges:
        if v not in index:
            visit(v)
    return found


def main(argv):
    show = "--edges" in argv
    roots = [a for a in argv if a != "--edges"]
    failed = False
    for root in roots:
        edges = arrows(modules(root))
        name = lambda m: "::".join(m) or "crate root"
        found = circles(edges)
        count = sum(len(t) for t in edges.values())
        print(f"{root}: {len(edges)} modules, {count} import arrows, {len(found)} import circles")
        for component in found:
            print("  circle:", " <-> ".join(sorted(name(m) for m in component)))
        for mod, targets in sorted(edges.items()):
            for t in sorted(targets):
                if show:
                    print(f"  {name(mod)} -> {name(t)}")
                if root.rstrip("/").endswith("experiments/src") and mod[:1] == ("shared",) and t[:1] != ("shared",):
                    print(f"  shared/ imports a stage: {name(mod)} -> {name(t)}")
                    failed = True
        failed |= bool(found)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
