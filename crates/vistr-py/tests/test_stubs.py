"""The type stubs describe the module as it is: every public class, function, method and
property on both sides, each documented."""

import ast
from pathlib import Path

import vistr
from vistr import _vistr

STUBS = Path(__file__).resolve().parents[1] / "python" / "vistr" / "_vistr.pyi"
#: Stub-only helpers (typing aids, not runtime objects).
TYPING_ONLY = {"Prediction", "FrameScore", "CycleScores", "ProfiledLikelihood", "FitSettings", "Reports"}


def stub_tree():
    return ast.parse(STUBS.read_text())


def test_every_runtime_name_is_in_the_stubs_and_documented():
    tree = stub_tree()
    classes = {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}
    functions = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
    public = {name for name in dir(_vistr) if not name.startswith("_")}
    assert public <= set(classes) | set(functions), public - set(classes) - set(functions)
    for name in public:
        node = classes.get(name) or functions[name]
        assert ast.get_docstring(node), f"{name} has no docstring"
    for name, node in classes.items():
        if name in TYPING_ONLY:
            continue
        runtime = getattr(_vistr, name)
        stubbed = {n.name for n in node.body if isinstance(n, ast.FunctionDef)}
        members = {m for m in vars(runtime) if not m.startswith("_")}
        assert members == stubbed - {"__init__", "__len__", "__iter__", "__getitem__"}, (name, members ^ stubbed)
        for n in node.body:
            if isinstance(n, ast.FunctionDef) and not n.name.startswith("__"):
                assert ast.get_docstring(n), f"{name}.{n.name} has no docstring"
    assert set(vistr.__all__) >= public
