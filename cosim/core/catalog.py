"""The catalogue of models: every concrete model class in ``plant_models`` and
``controller_models``, found by its declarations, so a new model needs no registration."""
from __future__ import annotations

import functools
import importlib
import inspect
import pkgutil

import controller_models
import plant_models
from cosim.core.errors import ConfigurationError
from plant_models.base import Model

__all__ = ["models", "get_model", "KINDS"]

KINDS = ("reference", "disturbance", "controller", "plant")


@functools.cache
def models() -> dict[str, type[Model]]:
    """All catalogue models by name, sorted by kind then name."""
    found: dict[str, type[Model]] = {}
    for package in (plant_models, controller_models):
        for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            module = importlib.import_module(info.name)
            for _, obj in inspect.getmembers(module, inspect.isclass):
                if (issubclass(obj, Model) and obj.__module__ == module.__name__
                        and obj.__dict__.get("name") and not inspect.isabstract(obj)):
                    _check_declarations(obj)
                    if obj.name in found and found[obj.name] is not obj:
                        raise ConfigurationError(
                            f"two models are called {obj.name!r}: "
                            f"{found[obj.name].__module__} and {obj.__module__}")
                    found[obj.name] = obj
    order = {kind: i for i, kind in enumerate(KINDS)}
    return dict(sorted(found.items(), key=lambda item: (order.get(item[1].kind, 99), item[0])))


def _check_declarations(cls: type[Model]) -> None:
    """Every FMI variable name of a model must be unique (modelDescription.xml requires it)."""
    seen: dict[str, str] = {}
    groups = (("parameter", [n for n, _, _ in cls.scalar_parameters()]),
              ("input", [n for p in cls.inputs for n in p.scalar_names()]),
              ("output", [n for p in cls.outputs for n in p.scalar_names()]),
              ("text output", [t.name for t in cls.text_outputs]))
    for role, names in groups:
        for name in names:
            if name in seen:
                raise ConfigurationError(
                    f"model {cls.name} ({cls.__module__}) declares {name!r} twice "
                    f"(as {seen[name]} and as {role})")
            seen[name] = role


def get_model(name: str) -> type[Model]:
    """The model class called ``name``; a ConfigurationError lists the valid names."""
    try:
        return models()[name]
    except KeyError:
        raise ConfigurationError(
            f"unknown model {name!r}; known models: {', '.join(models())}") from None
