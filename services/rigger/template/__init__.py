"""``--method template``: the parametric MakeHuman body (:mod:`bodycast.template_body`) fitted to
the capture, a displacement layer hugging the views' points, the template's own skin weights and
a texture baked into its UV layout. Modules: :mod:`.pose` (posing the template on a skeleton),
:mod:`.fit` (shape weights from bone lengths and points), :mod:`.displace` (the displacement
layer), :mod:`.bake` (texture), :mod:`.build` (the chain, front-only captures included).
"""
