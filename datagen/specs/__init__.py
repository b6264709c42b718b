"""Part specs: schema, loading, splitting meshes into parts, part frames."""
