"""The hand-written stub ``envs/unirider/_core.pyi`` against the compiled ``unirider._core``.

The stub cannot be generated from the Rust sources, so these tests keep it honest instead:
whatever the binding exports today, the stub must declare, with the same kind (class,
function, property, method, static method, class attribute) and, for everything callable,
the same parameters — names, order, kind (positional-only, keyword-only, …), which have
defaults, and the default values where the stub writes one (``...`` is accepted as "some
default"). Nothing in here names a particular function: a new keyword argument or method in
the binding fails these tests until the stub has it too.

Runtime signatures come from ``inspect.signature``, which reads the ``__text_signature__``
that PyO3 generates for every function, method and constructor. A callable without one is
compared by name and kind only; at most ``MAX_UNSIGNED`` such callables are tolerated, since
PyO3 normally gives every one a signature and a silent loss of them would hollow the test out.
"""

from __future__ import annotations

import ast
import inspect
from pathlib import Path
from typing import Any

import pytest
import unirider._core as core

STUB = Path(__file__).resolve().parents[1] / "envs" / "unirider" / "_core.pyi"

#: Attributes every extension module or class has; they are not API.
MODULE_DUNDERS = {
    "__all__",
    "__builtins__",
    "__cached__",
    "__doc__",
    "__file__",
    "__loader__",
    "__name__",
    "__package__",
    "__path__",
    "__spec__",
}
#: Callables that may lack a runtime signature before the test fails (see module doc).
MAX_UNSIGNED = 2

_NO_DEFAULT = object()
_ANY_DEFAULT = object()  # the stub wrote `= ...`


# --- the stub, parsed -------------------------------------------------------------------------


class StubParam:
    def __init__(self, name: str, kind: inspect._ParameterKind, default: Any) -> None:
        self.name, self.kind, self.default = name, kind, default


class StubFunction:
    def __init__(self, node: ast.FunctionDef) -> None:
        self.node = node
        self.name = node.name
        decorators = {_decorator_name(d) for d in node.decorator_list}
        if "property" in decorators:
            self.kind = "property"
        elif "staticmethod" in decorators:
            self.kind = "staticmethod"
        elif "classmethod" in decorators:
            self.kind = "classmethod"
        else:
            self.kind = "function"
        self.params = _stub_params(node.args)


def _decorator_name(node: ast.expr) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):  # e.g. @x.setter
        return node.attr
    if isinstance(node, ast.Call):
        return _decorator_name(node.func)
    return ast.dump(node)


def _literal(node: ast.expr) -> Any:
    if isinstance(node, ast.Constant) and node.value is Ellipsis:
        return _ANY_DEFAULT
    try:
        return ast.literal_eval(node)
    except ValueError:
        return _ANY_DEFAULT  # not a literal: accept any runtime default


def _stub_params(args: ast.arguments) -> list[StubParam]:
    P = inspect.Parameter
    positional = [(a, P.POSITIONAL_ONLY) for a in args.posonlyargs] + [(a, P.POSITIONAL_OR_KEYWORD) for a in args.args]
    defaults: list[Any] = [_NO_DEFAULT] * (len(positional) - len(args.defaults)) + [_literal(d) for d in args.defaults]
    out = [StubParam(a.arg, kind, d) for (a, kind), d in zip(positional, defaults, strict=True)]
    if args.vararg is not None:
        out.append(StubParam(args.vararg.arg, P.VAR_POSITIONAL, _NO_DEFAULT))
    for a, d in zip(args.kwonlyargs, args.kw_defaults, strict=True):
        out.append(StubParam(a.arg, P.KEYWORD_ONLY, _NO_DEFAULT if d is None else _literal(d)))
    if args.kwarg is not None:
        out.append(StubParam(args.kwarg.arg, P.VAR_KEYWORD, _NO_DEFAULT))
    return out


class StubClass:
    def __init__(self, node: ast.ClassDef) -> None:
        self.name = node.name
        self.members: dict[str, Any] = {}
        for item in node.body:
            if isinstance(item, ast.FunctionDef):
                # A property's setter repeats the name: keep the getter's entry.
                self.members.setdefault(item.name, StubFunction(item))
            else:
                for name in _assigned_names(item):
                    self.members[name] = item


def _assigned_names(node: ast.stmt) -> list[str]:
    if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
        return [node.target.id]
    if isinstance(node, ast.Assign):
        return [t.id for t in node.targets if isinstance(t, ast.Name)]
    return []


def _parse_stub() -> dict[str, Any]:
    tree = ast.parse(STUB.read_text(encoding="utf-8"), filename=str(STUB))
    names: dict[str, Any] = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            names[node.name] = StubClass(node)
        elif isinstance(node, ast.FunctionDef):
            names[node.name] = StubFunction(node)
        else:
            for name in _assigned_names(node):
                names[name] = node
    return names


STUB_NAMES = _parse_stub()


# --- the runtime module, listed ---------------------------------------------------------------


def _public_module_names() -> set[str]:
    return {n for n in dir(core) if n not in MODULE_DUNDERS and not (n.startswith("_") and not n.startswith("__"))}


def _public_class_members(cls: type) -> dict[str, Any]:
    """The class's own public members (from its __dict__, so the descriptor kind is visible)."""
    return {n: v for n, v in vars(cls).items() if not n.startswith("_")}


def _runtime_kind(raw: Any) -> str:
    if isinstance(raw, staticmethod):
        return "staticmethod"
    if isinstance(raw, classmethod) or type(raw).__name__ == "classmethod_descriptor":
        return "classmethod"
    if isinstance(raw, property) or inspect.isgetsetdescriptor(raw) or inspect.ismemberdescriptor(raw):
        return "property"
    if callable(raw):
        return "function"
    return "attribute"


def _signature(obj: Any) -> inspect.Signature | None:
    try:
        return inspect.signature(obj)
    except (ValueError, TypeError):
        return None


MODULE_CALLABLES = sorted(
    n for n in _public_module_names() if callable(getattr(core, n)) and not isinstance(getattr(core, n), type)
)
CLASSES = sorted(n for n in _public_module_names() if isinstance(getattr(core, n), type))
METHODS = sorted(
    (c, m)
    for c in CLASSES
    for m, raw in _public_class_members(getattr(core, c)).items()
    if _runtime_kind(raw) in ("function", "staticmethod", "classmethod")
)


# --- comparisons ------------------------------------------------------------------------------


def _describe(params: list[tuple[str, Any, bool, Any]]) -> str:
    parts = []
    for name, kind, has_default, default in params:
        mark = {
            inspect.Parameter.POSITIONAL_ONLY: "(pos-only)",
            inspect.Parameter.KEYWORD_ONLY: "(kw-only)",
            inspect.Parameter.VAR_POSITIONAL: "*",
            inspect.Parameter.VAR_KEYWORD: "**",
        }.get(kind, "")
        parts.append(f"{mark}{name}" + (f"={default!r}" if has_default else ""))
    return "(" + ", ".join(parts) + ")"


#: Defaults the binding reads from the core, where the runtime signature can only show ``...``:
#: the planner's settings (``MpcSettings::DEFAULT``), read back from a default planner.
CORE_DEFAULTS: dict[str, Any] = {"MPC.__init__": lambda: core.MPC(1.0).settings}


def _compare_params(
    where: str, runtime: inspect.Signature, stub: list[StubParam], drop_runtime_self: bool, drop_stub_self: bool
) -> None:
    # self: positional-only in a method's runtime signature, absent from a class's (the
    # constructor's), an ordinary first argument in the stub.
    rt = list(runtime.parameters.values())[1 if drop_runtime_self else 0 :]
    if drop_stub_self:
        assert stub and stub[0].name == "self", f"{where}: the stub's method has no self parameter"
    st = list(stub)[1 if drop_stub_self else 0 :]
    rt_view = [(p.name, p.kind, p.default is not inspect.Parameter.empty, p.default) for p in rt]
    st_view = [(p.name, p.kind, p.default is not _NO_DEFAULT, p.default) for p in st]
    shape_rt = [(n, k, d) for n, k, d, _ in rt_view]
    shape_st = [(n, k, d) for n, k, d, _ in st_view]
    assert shape_rt == shape_st, (
        f"{where}: parameters differ\n  runtime: {_describe(rt_view)}\n  stub:    {_describe(st_view)}"
    )
    for (name, _, has_default, rt_default), (_, _, _, st_default) in zip(rt_view, st_view, strict=True):
        if rt_default is Ellipsis and where in CORE_DEFAULTS:
            # A default the binding takes from the core (a Rust expression, shown as ...).
            rt_default = CORE_DEFAULTS[where]()[name]
        if has_default and st_default is not _ANY_DEFAULT:
            assert rt_default == st_default and type(rt_default) is type(st_default), (
                f"{where}: default of {name!r} is {rt_default!r} at runtime, {st_default!r} in the stub"
            )


def _check_callable(where: str, obj: Any, stub: StubFunction, drop_first: bool) -> None:
    sig = _signature(obj)
    if sig is None:  # counted by test_few_callables_lack_a_runtime_signature
        return
    _compare_params(where, sig, stub.params, drop_runtime_self=drop_first, drop_stub_self=drop_first)


# --- tests ------------------------------------------------------------------------------------


def test_the_stub_parses_and_declares_something() -> None:
    assert STUB.is_file(), STUB
    assert STUB_NAMES, "the stub declares nothing"


def test_module_names_match() -> None:
    runtime = _public_module_names()
    # Private typing helpers of the stub (`_FieldSpec`, a TypedDict) describe values, not members.
    stub = {n for n in STUB_NAMES if not (n.startswith("_") and not n.startswith("__"))}
    missing = sorted(runtime - stub)
    extra = sorted(stub - runtime)
    assert not missing, f"in unirider._core but not in _core.pyi: {missing}"
    assert not extra, f"in _core.pyi but not in unirider._core: {extra}"


def test_module_name_kinds_match() -> None:
    for name in sorted(_public_module_names() & set(STUB_NAMES)):
        obj, stub = getattr(core, name), STUB_NAMES[name]
        if isinstance(obj, type):
            assert isinstance(stub, StubClass), f"{name} is a class at runtime, not in the stub"
        elif callable(obj):
            assert isinstance(stub, StubFunction) and stub.kind == "function", (
                f"{name} is a function at runtime, not in the stub"
            )
        else:
            assert isinstance(stub, (ast.AnnAssign, ast.Assign)), f"{name} is a plain attribute at runtime"
            _check_annotation(name, obj, stub)


def _check_annotation(where: str, value: Any, node: ast.stmt) -> None:
    """Simple annotations (str, int, float, bool, list[X]) must describe the runtime value."""
    if not isinstance(node, ast.AnnAssign):
        return
    simple = {"str": str, "int": int, "float": (int, float), "bool": bool}
    ann = node.annotation
    if isinstance(ann, ast.Name) and ann.id in simple:
        assert isinstance(value, simple[ann.id]), f"{where}: annotated {ann.id}, is {type(value).__name__}"
    elif isinstance(ann, ast.Subscript) and isinstance(ann.value, ast.Name) and ann.value.id == "list":
        assert isinstance(value, list), f"{where}: annotated list, is {type(value).__name__}"
        inner = ann.slice
        if isinstance(inner, ast.Name) and inner.id in simple:
            bad = [v for v in value if not isinstance(v, simple[inner.id])]
            assert not bad, f"{where}: annotated list[{inner.id}], holds {bad[:3]}"


@pytest.mark.parametrize("name", MODULE_CALLABLES)
def test_function_signatures_match(name: str) -> None:
    stub = STUB_NAMES.get(name)
    if not isinstance(stub, StubFunction):
        pytest.fail(f"{name} is missing from the stub (or not a function there)")
    _check_callable(name, getattr(core, name), stub, drop_first=False)


@pytest.mark.parametrize("cls_name", CLASSES)
def test_class_members_match(cls_name: str) -> None:
    stub = STUB_NAMES.get(cls_name)
    if not isinstance(stub, StubClass):
        pytest.fail(f"class {cls_name} is missing from the stub")
    cls = getattr(core, cls_name)
    runtime = _public_class_members(cls)
    stub_public = {n: m for n, m in stub.members.items() if not n.startswith("_")}
    missing = sorted(set(runtime) - set(stub_public))
    extra = sorted(set(stub_public) - set(runtime))
    assert not missing, f"{cls_name}: in the runtime class but not in the stub: {missing}"
    assert not extra, f"{cls_name}: in the stub but not in the runtime class: {extra}"
    for name, raw in runtime.items():
        kind = _runtime_kind(raw)
        member = stub_public[name]
        where = f"{cls_name}.{name}"
        if kind == "attribute":  # a #[classattr]
            assert isinstance(member, (ast.AnnAssign, ast.Assign)), f"{where} is a class attribute at runtime"
            _check_annotation(where, raw, member)
        else:
            stub_kind = member.kind if isinstance(member, StubFunction) else "attribute"
            assert stub_kind == kind, f"{where} is a {kind} at runtime, a {stub_kind} in the stub"


@pytest.mark.parametrize("cls_name", CLASSES)
def test_constructor_signatures_match(cls_name: str) -> None:
    stub = STUB_NAMES.get(cls_name)
    if not isinstance(stub, StubClass):
        pytest.fail(f"class {cls_name} is missing from the stub")
    cls = getattr(core, cls_name)
    init = stub.members.get("__init__")
    sig = _signature(cls)
    if sig is None:  # counted by test_few_callables_lack_a_runtime_signature
        return
    if init is None:
        assert not sig.parameters, f"{cls_name}{sig} takes arguments; the stub has no __init__"
        return
    if not isinstance(init, StubFunction):
        pytest.fail(f"{cls_name}.__init__ in the stub is not a method")
    _compare_params(f"{cls_name}.__init__", sig, init.params, drop_runtime_self=False, drop_stub_self=True)


@pytest.mark.parametrize(("cls_name", "name"), METHODS, ids=[f"{c}.{m}" for c, m in METHODS])
def test_method_signatures_match(cls_name: str, name: str) -> None:
    stub = STUB_NAMES[cls_name].members.get(name) if isinstance(STUB_NAMES.get(cls_name), StubClass) else None
    if not isinstance(stub, StubFunction):
        pytest.fail(f"{cls_name}.{name} is missing from the stub (or not a method there)")
    cls = getattr(core, cls_name)
    kind = _runtime_kind(vars(cls)[name])
    _check_callable(f"{cls_name}.{name}", getattr(cls, name), stub, drop_first=kind != "staticmethod")


def test_few_callables_lack_a_runtime_signature() -> None:
    """The signature tests skip callables without a runtime signature; count them here."""
    callables = {name: getattr(core, name) for name in MODULE_CALLABLES}
    callables.update({f"{c}()": getattr(core, c) for c in CLASSES})
    callables.update({f"{c}.{m}": getattr(getattr(core, c), m) for c, m in METHODS})
    unsigned = [where for where, obj in callables.items() if _signature(obj) is None]
    assert len(unsigned) <= MAX_UNSIGNED, (
        f"{len(unsigned)} callables of unirider._core have no runtime signature, so their "
        f"parameters are not checked against the stub: {sorted(unsigned)}"
    )
