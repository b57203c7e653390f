// Shared by the three mesh targets (included, not a module of its own).

/// Parses and cleans `data`; a mesh that comes out must be valid.
fn check_mesh(data: &[u8], format: wdd::mesh::Format) {
    let Ok(raw) = wdd::mesh::parse(data, format) else {
        return;
    };
    let Ok((mesh, report)) = wdd::mesh::clean(raw) else {
        return;
    };
    let n = mesh.n_vertices();
    // Faces, or (a PLY without faces) a point cloud of at least four points.
    assert!(n >= 3 && (!mesh.faces.is_empty() || (format == wdd::mesh::Format::Ply && n >= 4)));
    assert!(mesh.vertices.iter().flatten().all(|c| c.is_finite()));
    for f in &mesh.faces {
        assert!(f.iter().all(|&i| (i as usize) < n));
        assert!(f[0] != f[1] && f[1] != f[2] && f[0] != f[2]);
    }
    assert_eq!(report.input_vertices - report.unreferenced_vertices, n);
    let _ = mesh.content_hash();
}
