"""bake-textures' algorithms: an object's real print and colour from posed real RGB-D frames
(sources: reading the frames; models: the meshes placed in the poses' frame; uvmap: texels
on the surface; observe: what a frame sees of them; combine: robust colours over frames;
fill: the unseen texels; objfile: the baked model on disk; sheet: drawing it back)."""
