"""The type stub names every public name of the package, and each function's stub takes the
same parameters as the function."""

import ast
import inspect
import os

import bstune

STUB = os.path.join(os.path.dirname(bstune.__file__), "__init__.pyi")


def stub_definitions():
    with open(STUB) as f:
        tree = ast.parse(f.read())
    out = {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            out[node.name] = node
        elif isinstance(node, ast.AnnAssign):
            out[node.target.id] = node
    return out


def test_the_stub_names_every_public_name():
    defined = stub_definitions()
    assert set(bstune.__all__) <= set(defined), set(bstune.__all__) - set(defined)


def test_each_functions_stub_has_its_parameters():
    defined = stub_definitions()
    for name in bstune.__all__:
        obj = getattr(bstune, name)
        node = defined[name]
        if inspect.isfunction(obj):
            a = node.args
            stub = [p.arg for p in a.posonlyargs + a.args + a.kwonlyargs]
            assert stub == list(inspect.signature(obj).parameters), name
