"""Networks of the policies (torch): temporal UNet, force policy, point encoder, vision policy."""
