"""The one registry style (rangedock._registry.Registry) behind estimators, sensor models and autopilots."""

from __future__ import annotations

import sys

import pytest

from rangedock._registry import Registry
from rangedock.errors import LinkError, ParameterError, ScenarioError


class _A:
    pass


class _B:
    pass


def test_register_lookup_and_listing_in_registration_order() -> None:
    reg: Registry[type] = Registry("widget")
    assert reg.register("b", _B) is _B
    decorated = reg.register("a")(_A)  # the decorator form returns the class unchanged
    assert decorated is _A
    assert reg.lookup("a") is _A and reg["b"] is _B
    assert reg.names() == ["b", "a"] == list(reg)
    assert len(reg) == 2 and "a" in reg and "c" not in reg and 3 not in reg
    assert dict(reg) == {"b": _B, "a": _A} and reg.get("c") is None


def test_a_name_is_registered_once() -> None:
    reg: Registry[type] = Registry("widget")
    reg.register("a", _A)
    with pytest.raises(ParameterError, match=r"widget 'a' is registered already \(as _A\); register _B under another"):
        reg.register("a", _B)
    with pytest.raises(ParameterError, match="registered already"):
        reg.register("a")(_A)  # the same object again too: one name, one registration
    assert reg.lookup("a") is _A and len(reg) == 1


@pytest.mark.parametrize("bad", ["", " a", "a ", 3, None])
def test_a_name_is_a_plain_non_empty_string(bad: object) -> None:
    reg: Registry[type] = Registry("widget")
    with pytest.raises(ParameterError, match="widget name must be a non-empty string"):
        reg.register(bad, _A)  # type: ignore[arg-type]
    assert len(reg) == 0


@pytest.mark.parametrize("error", [ParameterError, ScenarioError, LinkError])
def test_an_unknown_name_raises_the_kinds_error_listing_the_names(error: type[Exception]) -> None:
    reg: Registry[type] = Registry("widget", unknown=error, hint=" (register_widget adds one)")
    reg.register("b", _B)
    reg.register("a", _A)
    with pytest.raises(error, match=r"^unknown widget 'c'; known: b, a \(register_widget adds one\)$"):
        reg.lookup("c")
    with pytest.raises(error, match="unknown widget None; known: b, a"):
        reg.lookup(None)
    with pytest.raises(KeyError):  # the mapping keeps a mapping's contract
        reg["c"]


def test_modules_are_imported_on_the_first_read_and_a_missing_one_is_skipped(tmp_path, monkeypatch) -> None:
    package = tmp_path / "regpkg_test"
    package.mkdir()
    (package / "__init__.py").write_text("from rangedock._registry import Registry\nREG = Registry('widget', "
                                         "modules=('regpkg_test.shipped', 'regpkg_test.not_installed'))\n")
    (package / "shipped.py").write_text("from regpkg_test import REG\n\n@REG.register('shipped')\nclass Shipped:\n"
                                        "    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import regpkg_test  # type: ignore[import-not-found]

    try:
        assert "regpkg_test.shipped" not in sys.modules  # nothing imported before a read
        assert regpkg_test.REG.names() == ["shipped"]
        assert regpkg_test.REG.lookup("shipped").__module__ == "regpkg_test.shipped"
    finally:
        for name in [m for m in sys.modules if m.startswith("regpkg_test")]:
            del sys.modules[name]


def test_a_module_that_fails_to_import_fails_every_read(tmp_path, monkeypatch) -> None:
    (tmp_path / "regbroken_test.py").write_text("raise RuntimeError('broken stack')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    reg: Registry[type] = Registry("widget", modules=("regbroken_test",))
    try:
        for _ in range(2):  # not only the first: an incomplete registry never answers
            with pytest.raises(RuntimeError, match="broken stack"):
                reg.names()
    finally:
        sys.modules.pop("regbroken_test", None)


def test_restored_undoes_what_was_registered_inside() -> None:
    reg: Registry[type] = Registry("widget")
    reg.register("a", _A)
    with reg.restored():
        reg.register("b", _B)
        assert reg.names() == ["a", "b"]
    assert reg.names() == ["a"]
    with pytest.raises(RuntimeError, match="boom"), reg.restored():
        reg.register("b", _B)
        raise RuntimeError("boom")
    assert reg.names() == ["a"]  # on an error too
    reg.register("b", _B)  # the name is free again
