# @package head.stego
# The MLP head trained with stego labels. Default location: $FLINT_HEADS/stego.safetensors (FLINT_HEADS
# defaults to ./heads); override with head.stego.checkpoint=PATH.
name: mlp
checkpoint: ${oc.env:FLINT_HEADS,heads}/stego.safetensors
