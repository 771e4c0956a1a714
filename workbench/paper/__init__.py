"""The paper layer: the spacecraft scenario, plant and linearisation, the paper's design, tables,
figures, diagnostics, studies' building blocks and ``reproduce``, on top of the array core."""
