"""``python -m bapp.cli``: the same program as the ``bapp-run`` console script."""

if __name__ == "__main__":
    import runpy

    runpy.run_module("bapp.cli._entry", run_name="__main__", alter_sys=True)
