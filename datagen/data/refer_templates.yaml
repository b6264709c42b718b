# Sentence templates of `datagen refer`, one list per kind; a template is picked at random
# (seeded) per expression and its index recorded as the ref's template_id.
# Fields: {name} the object's name, {color} its colour word, {where} on the left / at the
# top / in the middle ..., {relation} to the left of / on top of / closest to the camera ...,
# {anchor} the anchor's name, {part} the part's name, {object} the phrase of its object.
class:
  - "the {name}"
  - "a {name} on a table in simulation engine"   # the seed paper's prompt style
  - "{name}"
attribute:
  - "the {color} {name}"
  - "a {color} {name} on a table in simulation engine"
location:
  - "the {name} {where}"
  - "the {name} {where} of the image"
relation:
  - "the {name} {relation} the {anchor}"
  - "a {name} {relation} the {anchor} on a table in simulation engine"
superlative:
  - "the {name} {relation}"
part:
  - "the {part} of {object}"
