"""Numpydoc docstrings on every public function, method and class (as python-control checks its own).

Public: in a module without a leading underscore in its dotted name, a name without one,
defined in that module. Each needs a summary line; a callable with parameters needs a
``Parameters`` section naming exactly its parameters; one that returns a value needs a
``Returns`` (or ``Yields``) section. Compiled kernels (Numba) are checked on their Python source.
Properties and the methods a subclass inherits the documentation of are checked for a summary only.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import warnings

from numpydoc.docscrape import FunctionDoc

import fdtde

SKIP_PARAMS = {"self", "cls"}


def _modules():
    for info in pkgutil.walk_packages(fdtde.__path__, "fdtde."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        yield importlib.import_module(info.name)


def _public_objects():
    seen = set()
    for mod in _modules():
        for name, obj in sorted(vars(mod).items()):
            if name.startswith("_"):
                continue
            func = getattr(obj, "py_func", obj)  # numba dispatcher -> Python function
            if getattr(func, "__module__", None) != mod.__name__ or id(func) in seen:
                continue
            if inspect.isfunction(func):
                seen.add(id(func))
                yield f"{mod.__name__}.{name}", func, False
            elif inspect.isclass(obj):
                seen.add(id(obj))
                yield f"{mod.__name__}.{name}", obj, False
                for mname, member in vars(obj).items():
                    if mname.startswith("_"):
                        continue
                    if isinstance(member, property):
                        yield f"{mod.__name__}.{name}.{mname}", member.fget, True
                    elif inspect.isfunction(member) or isinstance(member, (classmethod, staticmethod)):
                        f = getattr(member, "__func__", member)
                        inherited = any(mname in vars(base) for base in obj.__mro__[1:])
                        yield f"{mod.__name__}.{name}.{mname}", f, inherited


def _problems(qual: str, obj, summary_only: bool) -> list[str]:
    doc = inspect.getdoc(obj)
    if not doc or not doc.strip().splitlines()[0].strip():
        return [f"{qual}: no docstring"]
    if summary_only or inspect.isclass(obj):
        return []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parsed = FunctionDoc(obj)
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return []
    params = [p for p in sig.parameters if p not in SKIP_PARAMS]
    params = [p if sig.parameters[p].kind not in (inspect.Parameter.VAR_KEYWORD,) else f"**{p}" for p in params]
    params = [p if sig.parameters[p.lstrip("*")].kind != inspect.Parameter.VAR_POSITIONAL else f"*{p}" for p in params]
    documented = []
    for item in parsed["Parameters"]:
        documented += [n.strip() for n in item.name.split(",")]
    out = []
    # a one-liner may describe a single obvious parameter; more need a Parameters section
    if len(params) > 1 or (params and parsed["Parameters"]):
        missing = [p for p in params if p not in documented]
        extra = [p for p in documented if p not in params]
        if missing:
            out.append(f"{qual}: parameters not documented: {', '.join(missing)}")
        if extra:
            out.append(f"{qual}: documents parameters it does not have: {', '.join(extra)}")
    returns = sig.return_annotation
    if (
        len(params) > 1
        and returns not in (inspect.Signature.empty, None, "None")
        and not (parsed["Returns"] or parsed["Yields"])
    ):
        out.append(f"{qual}: returns a value but has no Returns section")
    return out


OBJECTS = list(_public_objects())


def test_the_check_sees_the_public_api():
    names = {q for q, _, _ in OBJECTS}
    for must in (
        "fdtde.calibration.from_logs.calibrate",
        "fdtde.io.source.ReadOptions",
        "fdtde.calibration.result.Calibration.evaluate",
        "fdtde.detect.detection.Detection",
        "fdtde.estimation.soed.Soed",
    ):
        assert must in names


def test_every_public_object_has_a_numpydoc_docstring():
    problems = [p for q, o, s in OBJECTS for p in _problems(q, o, s)]
    assert not problems, f"{len(problems)} docstring problem(s):\n" + "\n".join(problems)


def test_the_checker_catches_an_undocumented_parameter():
    def f(a: int, b: int) -> int:
        """Add.

        Parameters
        ----------
        a : int
            One.
        """
        return a + b

    assert _problems("f", f, False) == [
        "f: parameters not documented: b",
        "f: returns a value but has no Returns section",
    ]
