"""The vmc service: VMC protocol out (a bodycast stream drives any VRM avatar app) and in (a VMC
performer drives a bodycast avatar in the camera's place)."""
