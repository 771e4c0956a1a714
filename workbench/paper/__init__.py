"""The paper layer: the paper's scenario, nominal model and design, tables, figures, diagnostics,
studies' building blocks and ``reproduce``, on top of the spacecraft layer (``workbench.spacecraft``)
and the array core."""
