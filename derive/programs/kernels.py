"""The generated kernels a filter program calls: every spec of derive/derivation.py printed
for the C and scalar backends, by its name (derive/translate/model.py kernel_catalog). A program
imports their names from here to be valid Python; it is never run."""


def __getattr__(name):
    raise RuntimeError(f"{name}: filter programs are translated by derive/translate/, not run")
