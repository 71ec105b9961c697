"""Registration: 3D video (a mesh per frame) onto one template, as 4D video.

:mod:`~surfanim.registration.surface` finds closest points on a mesh;
:mod:`~surfanim.registration.deform` fits the template to one frame, coarse (an embedded
deformation graph) to fine (Laplacian detail).
"""
