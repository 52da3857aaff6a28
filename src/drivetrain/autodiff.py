"""Forward-mode automatic differentiation of the network's kernels by source transformation.

A component kernel (:mod:`drivetrain.dct.components`) is written once, for values: it reads the
state ``y``, adds its forces and rates to ``f`` with :func:`drivetrain.jit.add_at` and writes its
outputs to ``rec``. :func:`jacobian_kernel` reads that source and writes a second function, the
kernel's Jacobian, that adds d(f)/d(y) to ``J`` instead:

* every place the kernel reads ``y[i]`` (or ``pick(y, i)``) is one direction of differentiation,
  with its column ``i`` (a read site, not a state: two sites reading the same entry are two
  directions whose contributions add up in J);
* every intermediate value that depends on ``y`` carries its tangents, one scalar per direction it
  depends on (structurally zero tangents are never written, so the generated code has the sparsity of
  the law, and a hand-written Jacobian's operation count);
* the laws and helpers it calls (:mod:`drivetrain.mechanics.laws`) are inlined and differentiated
  the same way, through the rules below for NumPy's elementary functions;
* ``add_at(f, r, v)`` becomes ``J[r, c_k] += dv/dy_k`` for every direction k of v (rows below
  ``lim`` only: the energy accumulators are quadratures, nothing depends on them); ``rec`` writes are
  dropped. Branches (``if mapped:``, on a parameter; a comparison of states would do too) are kept,
  with the tangents of both paths merged: the derivative is that of the path taken.

The derivative rules: sums and products; a / b; tanh (its derivative as 4 e / (1 + e)^2, e =
exp(-2 |x|): no cancellation far out on the tails, where 1 - tanh^2 loses every digit); exp, sin,
cos, arctan, sqrt; abs (sign x); minimum and maximum (the derivative of the selected argument, ties
to the first); mod (1 in its first argument); ``sel`` (the derivative of the selected branch);
comparisons, sign, floor, int and searchsorted are piecewise constant (derivative 0).

The result is exact (no difference quotient) and, compiled by numba as one scalar function, as fast as
derivatives written by hand. Written here because no maintained library differentiates
numba-compiled NumPy code (JAX and the like trace their own array types).
"""
from __future__ import annotations

import ast
import inspect
import textwrap
from dataclasses import dataclass, field

#: NumPy functions whose result is piecewise constant in their arguments (derivative 0)
CONSTANT_CALLS = {"sign", "floor", "ceil", "searchsorted", "int", "float", "isfinite", "round"}
#: the array of states whose reads are the directions, the force array and the outputs; the Jacobian
#: and its row limit, which take the places of f and rec in the generated function's parameters
STATE, FORCE, RECORD = "y", "f", "rec"
JAC, LIMIT = "J", "lim"


class DifferentiationError(ValueError):
    """The kernel uses a construct the transformation does not differentiate."""


@dataclass
class _Val:
    """A value (an expression: a name, a temporary or an inactive expression) and its tangents
    (direction -> expression; missing: structurally 0)."""

    v: str
    d: dict = field(default_factory=dict)


def _func_name(node: ast.AST) -> tuple[str | None, str]:
    """('np', 'tanh') for np.tanh, (None, 'sel') for sel."""
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
        return node.value.id, node.attr
    if isinstance(node, ast.Name):
        return None, node.id
    return None, ""


class _Renamer(ast.NodeTransformer):
    def __init__(self, names: dict[str, str]):
        self.names = names

    def visit_Name(self, node: ast.Name) -> ast.Name:
        if node.id in self.names:
            return ast.copy_location(ast.Name(self.names[node.id], node.ctx), node)
        return node


def _function_ast(fn) -> ast.FunctionDef:
    fn = getattr(fn, "py_func", fn)
    tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
    fdef = tree.body[0]
    if not isinstance(fdef, ast.FunctionDef):
        raise DifferentiationError(f"{fn.__name__}: not a function definition")
    return fdef


class _Transformer:
    """Writes the Jacobian of one kernel, statement by statement (see the module docstring)."""

    def __init__(self, namespace: dict):
        self.ns = namespace
        self.lines: list[str] = []
        self.depth = 1
        self.tan: dict[str, set] = {}       # active variable -> its directions
        self.cols: list[str] = []           # direction -> the variable holding its column of y
        self.n = 0

    # ------------------------------------------------------------------ emitting
    def emit(self, line: str) -> None:
        self.lines.append("    " * self.depth + line)

    def tmp(self, stem: str = "t") -> str:
        self.n += 1
        return f"_ad_{stem}{self.n}"

    def bind(self, name: str, val: _Val) -> None:
        """name = val, with its tangent variables name__d<k>."""
        self.emit(f"{name} = {val.v}")
        for k, e in sorted(val.d.items()):
            self.emit(f"{name}__d{k} = {e}")
        self.tan[name] = set(val.d)

    def temp(self, value: str, d: dict) -> _Val:
        name = self.tmp()
        self.bind(name, _Val(value, d))
        return _Val(name, {k: f"{name}__d{k}" for k in d})

    def tangents(self, v: _Val, d: dict) -> _Val:
        """The tangents ``d`` of the temporary ``v`` (bound without any), once its value is known."""
        for k, e in sorted(d.items()):
            self.emit(f"{v.v}__d{k} = {e}")
        self.tan[v.v] = set(d)
        return _Val(v.v, {k: f"{v.v}__d{k}" for k in d})

    def modulus(self, a: _Val, b: _Val, node: ast.AST) -> _Val:
        """a mod b (b constant in y): the derivative of a."""
        if b.d:
            raise DifferentiationError(f"a modulus depending on y: {ast.unparse(node)}")
        return self.temp(f"np.mod({a.v}, {b.v})", dict(a.d))

    # ------------------------------------------------------------------ activity
    def active(self, node: ast.AST) -> bool:
        """Does the value of ``node`` depend on y (through a read or an active variable)?"""
        if isinstance(node, (ast.Compare, ast.BoolOp)):
            return False
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.Not, ast.Invert)):
            return False
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.BitAnd, ast.BitOr, ast.BitXor)):
            return False
        if isinstance(node, ast.Call) and _func_name(node.func)[1] in CONSTANT_CALLS:
            return False
        if isinstance(node, ast.Name):
            return node.id == STATE or bool(self.tan.get(node.id))
        return any(self.active(c) for c in ast.iter_child_nodes(node))

    # ------------------------------------------------------------------ expressions
    def expr(self, node: ast.AST):
        """_Val of an expression (a list of _Val for a call returning a tuple)."""
        if not self.active(node):
            return _Val(ast.unparse(node))
        if isinstance(node, ast.Name):
            return _Val(node.id, {k: f"{node.id}__d{k}" for k in self.tan[node.id]})
        if isinstance(node, ast.Subscript):
            if isinstance(node.value, ast.Name) and node.value.id == STATE:
                return self.read(node.slice)
            if isinstance(node.value, ast.Call) and isinstance(node.slice, ast.Constant):
                out = self.expr(node.value)
                return out[node.slice.value]
            raise DifferentiationError(f"cannot differentiate the subscript {ast.unparse(node)}")
        if isinstance(node, ast.BinOp):
            return self.binop(node)
        if isinstance(node, ast.UnaryOp):
            a = self.expr(node.operand)
            if isinstance(node.op, ast.UAdd):
                return a
            if isinstance(node.op, ast.USub):
                return self.temp(f"-{a.v}", {k: f"-{e}" for k, e in a.d.items()})
        if isinstance(node, ast.Call):
            return self.call(node)
        if isinstance(node, ast.IfExp):
            if self.active(node.test):
                raise DifferentiationError(f"a condition on y in an expression: {ast.unparse(node)}")
            a, b = self.expr(node.body), self.expr(node.orelse)
            return self.select(ast.unparse(node.test), a, b)
        raise DifferentiationError(f"cannot differentiate {ast.unparse(node)}")

    def read(self, index: ast.AST) -> _Val:
        """A read of y: a new direction, its column the (inactive) index."""
        if self.active(index):
            raise DifferentiationError(f"an index computed from y: {ast.unparse(index)}")
        k = len(self.cols)
        col = f"_ad_c{k}"
        self.cols.append(col)
        self.emit(f"{col} = {ast.unparse(index)}")
        return self.temp(f"{STATE}[{col}]", {k: "1.0"})

    def select(self, cond: str, a: _Val, b: _Val) -> _Val:
        keys = sorted(set(a.d) | set(b.d))
        return self.temp(f"sel({cond}, {a.v}, {b.v})",
                         {k: f"sel({cond}, {a.d.get(k, '0.0')}, {b.d.get(k, '0.0')})" for k in keys})

    def binop(self, node: ast.BinOp) -> _Val:
        a, b = self.expr(node.left), self.expr(node.right)
        op = node.op
        keys = sorted(set(a.d) | set(b.d))
        sym = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**", ast.Mod: "%"}.get(type(op))
        if sym is None:
            raise DifferentiationError(f"cannot differentiate the operator in {ast.unparse(node)}")
        value = f"({a.v}) {sym} ({b.v})"
        if isinstance(op, (ast.Add, ast.Sub)):
            d = {}
            for k in keys:
                da, db = a.d.get(k), b.d.get(k)
                if db is None:
                    d[k] = da
                elif da is None:
                    d[k] = db if sym == "+" else f"-{db}"
                else:
                    d[k] = f"{da} {sym} {db}"
            return self.temp(value, d)
        if isinstance(op, ast.Mult):
            d = {}
            for k in keys:
                terms = ([f"{a.d[k]} * ({b.v})"] if k in a.d else []) + ([f"({a.v}) * {b.d[k]}"] if k in b.d else [])
                d[k] = " + ".join(terms)
            return self.temp(value, d)
        if isinstance(op, ast.Div):
            q = self.temp(value, {})
            return self.tangents(q, {k: (f"({a.d[k]} - ({q.v}) * {b.d[k]}) / ({b.v})" if k in b.d and k in a.d else
                                         f"-({q.v}) * {b.d[k]} / ({b.v})" if k in b.d else f"{a.d[k]} / ({b.v})")
                                     for k in keys})
        if isinstance(op, ast.Mod):
            return self.modulus(a, b, node)
        if b.d:
            raise DifferentiationError(f"an exponent depending on y: {ast.unparse(node)}")
        return self.temp(value, {k: f"({b.v}) * ({a.v}) ** (({b.v}) - 1) * {e}" for k, e in a.d.items()})

    def call(self, node: ast.Call):
        mod, name = _func_name(node.func)
        if node.keywords:
            raise DifferentiationError(f"keyword arguments in an active call: {ast.unparse(node)}")
        if mod == "np":
            args = [self.expr(a) for a in node.args]
            return self.elementary(name, args, node)
        if mod is None and name == "sel":
            if self.active(node.args[0]):
                raise DifferentiationError(f"a condition on y in {ast.unparse(node)}")
            return self.select(ast.unparse(node.args[0]), self.expr(node.args[1]), self.expr(node.args[2]))
        if mod is None and name == "pick" and isinstance(node.args[0], ast.Name) and node.args[0].id == STATE:
            return self.read(node.args[1])
        if mod is None and name in self.ns and callable(self.ns[name]):
            return self.inline(self.ns[name], node.args)
        raise DifferentiationError(f"cannot differentiate the call {ast.unparse(node)}")

    def elementary(self, name: str, args: list[_Val], node: ast.AST) -> _Val:
        if name in ("minimum", "maximum"):
            a, b = args
            cmp = "<=" if name == "minimum" else ">="
            return self.select(f"({a.v}) {cmp} ({b.v})", a, b)
        if name == "mod":
            return self.modulus(*args, node)
        if len(args) != 1:
            raise DifferentiationError(f"cannot differentiate np.{name} of {len(args)} arguments")
        x = args[0]
        v = self.temp(f"np.{name}({x.v})", {})
        if name == "tanh":
            e = self.temp(f"np.exp(-2.0 * np.abs({x.v}))", {})
            g = f"4.0 * {e.v} / ((1.0 + {e.v}) * (1.0 + {e.v}))"
        elif name == "exp":
            g = v.v
        elif name == "sin":
            g = f"np.cos({x.v})"
        elif name == "cos":
            g = f"-np.sin({x.v})"
        elif name == "arctan":
            g = f"1.0 / (1.0 + ({x.v}) * ({x.v}))"
        elif name == "sqrt":
            g = f"0.5 / {v.v}"
        elif name == "abs":
            g = f"np.sign({x.v})"
        else:
            raise DifferentiationError(f"no derivative rule for np.{name}")
        gv = self.temp(g, {})
        return self.tangents(v, {k: f"{gv.v} * {e}" for k, e in x.d.items()})

    # ------------------------------------------------------------------ inlining a law or helper
    def inline(self, fn, arg_nodes: list[ast.AST]):
        fdef = _function_ast(fn)
        params = [a.arg for a in fdef.args.args]
        defaults = fdef.args.defaults
        if len(arg_nodes) > len(params) or len(arg_nodes) < len(params) - len(defaults):
            raise DifferentiationError(f"{fdef.name}: {len(arg_nodes)} arguments for {len(params)} parameters")
        arg_nodes = list(arg_nodes) + list(defaults[len(defaults) - (len(params) - len(arg_nodes)):])
        stored = {n.id for n in ast.walk(fdef) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)}
        self.n += 1
        prefix = f"_ad_{fdef.name}{self.n}_"
        names = {p: prefix + p for p in params} | {s: prefix + s for s in stored}
        body = [_Renamer(names).visit(s) for s in fdef.body]
        for p, a in zip(params, arg_nodes):
            if isinstance(a, ast.Name) and a.id in (STATE, FORCE, RECORD):
                names_alias = {prefix + p: a.id}       # the arrays pass through under their own names
                body = [_Renamer(names_alias).visit(s) for s in body]
            else:
                self.bind(prefix + p, self.expr(a))
        out = None
        caller, self.ns = self.ns, getattr(fn, "py_func", fn).__globals__
        for s in body:
            if isinstance(s, ast.Return):
                if s is not body[-1]:
                    raise DifferentiationError(f"{fdef.name}: a return before the end")
                if isinstance(s.value, ast.Tuple):
                    out = [self.expr(e) for e in s.value.elts]
                else:
                    out = self.expr(s.value) if s.value is not None else None
            else:
                self.stmt(s)
        self.ns = caller
        return out

    # ------------------------------------------------------------------ statements
    def assign(self, target: ast.AST, val) -> None:
        if isinstance(target, ast.Name):
            if isinstance(val, list):
                raise DifferentiationError(f"a tuple assigned to {target.id}")
            self.bind(target.id, val)
        elif isinstance(target, ast.Tuple):
            if not isinstance(val, list) or len(val) != len(target.elts):
                raise DifferentiationError(f"cannot unpack into {ast.unparse(target)}")
            for t, v in zip(target.elts, val):
                self.assign(t, v)
        elif isinstance(target, ast.Subscript) and isinstance(target.value, ast.Name) and target.value.id == RECORD:
            pass                                    # outputs: not part of the Jacobian
        else:
            raise DifferentiationError(f"cannot differentiate an assignment to {ast.unparse(target)}")

    def stmt(self, s: ast.stmt) -> None:
        if isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant):
            return                                  # a docstring
        if isinstance(s, ast.Assign):
            if len(s.targets) != 1:
                raise DifferentiationError(f"chained assignment: {ast.unparse(s)}")
            target = s.targets[0]
            if not self.active(s.value) and not (isinstance(target, ast.Subscript)):
                self.emit(ast.unparse(s))
                for n in ast.walk(target):
                    if isinstance(n, ast.Name):
                        self.tan[n.id] = set()
                return
            if isinstance(target, ast.Tuple) and isinstance(s.value, ast.Tuple):
                vals = [self.expr(e) for e in s.value.elts]
            else:
                vals = self.expr(s.value)
            self.assign(target, vals)
            return
        if isinstance(s, ast.AugAssign):
            self.stmt(ast.Assign([ast.Name(s.target.id, ast.Store())],
                                 ast.BinOp(ast.Name(s.target.id, ast.Load()), s.op, s.value)))
            return
        if isinstance(s, ast.Expr) and isinstance(s.value, ast.Call):
            mod, name = _func_name(s.value.func)
            if name == "add_at" and mod is None:
                arr, row, value = s.value.args
                if not (isinstance(arr, ast.Name) and arr.id == FORCE):
                    raise DifferentiationError(f"add_at to {ast.unparse(arr)}")
                val = self.expr(value)
                if val.d:
                    r = self.tmp("r")
                    self.emit(f"{r} = {ast.unparse(row)}")
                    self.emit(f"if {r} < {LIMIT}:")
                    for k, e in sorted(val.d.items()):
                        self.emit(f"    {JAC}[{r}, {self.cols[k]}] += {e}")
                return
            if mod is None and name in self.ns and callable(self.ns[name]):
                self.inline(self.ns[name], s.value.args)
                return
            raise DifferentiationError(f"cannot differentiate the statement {ast.unparse(s)}")
        if isinstance(s, ast.If):
            self.branch(s)
            return
        if isinstance(s, ast.Pass):
            return
        raise DifferentiationError(f"cannot differentiate the statement {ast.unparse(s)}")

    def branch(self, s: ast.If) -> None:
        """if/else on a condition (piecewise constant): both paths, their tangents merged."""
        if self.active(s.test):
            raise DifferentiationError(f"a branch on y: if {ast.unparse(s.test)}")
        before = {k: set(v) for k, v in self.tan.items()}
        ends = []
        blocks = []
        for body in (s.body, s.orelse):
            self.tan = {k: set(v) for k, v in before.items()}
            start = len(self.lines)
            self.depth += 1
            for b in body:
                self.stmt(b)
            self.depth -= 1
            blocks.append(self.lines[start:])
            del self.lines[start:]
            ends.append(self.tan)
        merged = {}
        for name in set(ends[0]) | set(ends[1]):
            merged[name] = ends[0].get(name, set()) | ends[1].get(name, set())
        self.emit(f"if {ast.unparse(s.test)}:")
        for i, (block, end) in enumerate(zip(blocks, ends)):
            if i == 1:
                self.emit("else:")
            self.lines.extend(block)
            pad = "    " * (self.depth + 1)
            for name, keys in sorted(merged.items()):
                for k in sorted(keys - end.get(name, set())):
                    self.lines.append(f"{pad}{name}__d{k} = 0.0")
            if not block and not any(merged[n] - end.get(n, set()) for n in merged):
                self.lines.append(pad + "pass")
        self.tan = merged


def jacobian_source(kernel, namespace: dict, name: str = "") -> str:
    """The source of the Jacobian of ``kernel`` (see the module docstring): the same parameters with
    ``f`` replaced by ``J`` (the Jacobian, rows and columns in y indexing, added to) and ``rec`` by
    ``lim`` (rows from ``lim`` on, the accumulators, are not written). ``namespace``: the globals
    of the kernel's module (its laws, helpers and column constants)."""
    fdef = _function_ast(kernel)
    params = [a.arg for a in fdef.args.args]
    if FORCE not in params or RECORD not in params:
        raise DifferentiationError(f"{fdef.name}: a kernel takes {FORCE} and {RECORD}")
    tr = _Transformer(namespace)
    for s in fdef.body:
        tr.stmt(s)
    head = ", ".join(JAC if p == FORCE else LIMIT if p == RECORD else p for p in params)
    # a direction first read inside a branch has a column on every path (its tangents are 0 there)
    init = ["    " + f"{c} = 0" for c in tr.cols]
    doc = f'    """d(f)/d(y) of :func:`{fdef.name}`, generated by drivetrain.autodiff."""'
    return "\n".join([f"def {name or 'jac_' + fdef.name}({head}):", doc, *init, *tr.lines]) + "\n"


def jacobian_kernel(kernel, namespace: dict, decorate, name: str):
    """The compiled Jacobian of ``kernel``: :func:`jacobian_source`, executed in ``namespace`` (the
    kernel's module globals, where it is defined as ``name``) and passed to ``decorate`` (e.g.
    ``drivetrain.jit.jitable(inline=True)``). The source is kept on the function as ``__source__``."""
    src = jacobian_source(kernel, namespace, name)
    # executed in the module's own namespace: numba caches only functions whose globals are a module's
    exec(compile(src, f"<drivetrain.autodiff {name}>", "exec"), namespace)
    fn = namespace[name]
    fn.__source__ = src
    return decorate(fn)
