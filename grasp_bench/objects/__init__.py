"""The objects: procedural and imported meshes, their repair, mass properties and the catalogue."""
