//! Unit tests of the render plugin's main-world side (no GPU).

use bevy::app::App;
use bevy::asset::Assets;
use bevy::camera::visibility::{RenderLayers, ViewVisibility, Visibility};
use bevy::color::Color;
use bevy::ecs::prelude::*;
use bevy::math::Vec2;
use bevy::mesh::{Mesh, Mesh2d, Mesh3d};
use bevy::pbr::{MeshMaterial3d, StandardMaterial};
use bevy::render::storage::ShaderBuffer;

use crate::plugin::{MudSurface, SurfacePoints, SurfaceSprings};

use super::*;
use super::{
    buffers::{BUFFERS, BufferKind, BufferLimits, EMPTY_BUFFER_BYTES, LayerSizes, uniform},
    state::MudRenderState,
    style::{MudBaseMaterial, MudLayers, MudStyle},
    upload::fits_render_state,
};
use crate::model::{Lattice, SimParams};
use crate::plugin::SurfaceControl;

fn render_app() -> App {
    main_world_app()
}

fn grid(w: usize, h: usize) -> Lattice {
    Lattice::grid(w, h).spacing(0.1).build().unwrap()
}

#[test]
fn render_layer_boxes_hold_the_points_and_grow_with_them() {
    use bevy::camera::primitives::Aabb;
    let mut app = render_app();
    let e = spawn(&mut app, grid(6, 5), MudLayers::default());
    let layers = state(&app, e).layer_entities();
    let boxes = |app: &App| layers.map(|l| *app.world().get::<Aabb>(l).expect("a box"));
    let holds = |aabb: &Aabb, p: Vec2| {
        let (lo, hi) = (aabb.min(), aabb.max());
        lo.x <= p.x && p.x <= hi.x && lo.y <= p.y && p.y <= hi.y
    };
    let first = boxes(&app);
    let positions = app
        .world()
        .get::<SurfacePoints>(e)
        .unwrap()
        .positions
        .clone();
    for aabb in &first {
        assert!(positions.iter().all(|&p| holds(aabb, p)));
        assert_eq!(aabb.min().z, 0.0);
        assert!(aabb.max().z > 0.0);
    }
    // A point far outside: the boxes grow to hold it.
    let far = Vec2::new(100.0, -50.0);
    app.world_mut()
        .get_mut::<SurfacePoints>(e)
        .unwrap()
        .positions_mut()[3] = far;
    app.update();
    let second = boxes(&app);
    assert!(second.iter().all(|aabb| holds(aabb, far)));
    assert_ne!(first[0].max(), second[0].max());
    // Moving back inside keeps the box (no shrinking every frame).
    app.world_mut()
        .get_mut::<SurfacePoints>(e)
        .unwrap()
        .positions_mut()[3] = positions[3];
    app.update();
    assert_eq!(boxes(&app)[0].max(), second[0].max());
}

#[test]
fn render_layers_of_a_surface_reach_its_layer_entities() {
    let mut app = render_app();
    let e = spawn(&mut app, grid(6, 5), MudLayers::default());
    let layers = state(&app, e).layer_entities();
    let on = |app: &App| layers.map(|l| app.world().get::<RenderLayers>(l).cloned());
    assert_eq!(on(&app), [None, None, None]);
    app.world_mut().entity_mut(e).insert(RenderLayers::layer(3));
    app.update();
    assert_eq!(on(&app), [(); 3].map(|()| Some(RenderLayers::layer(3))));
    app.world_mut().entity_mut(e).insert(RenderLayers::layer(5));
    app.update();
    assert_eq!(on(&app), [(); 3].map(|()| Some(RenderLayers::layer(5))));
    app.world_mut().entity_mut(e).remove::<RenderLayers>();
    app.update();
    assert_eq!(on(&app), [None, None, None]);
    // A surface spawned with layers gives them to its layer entities from the start.
    let f = app
        .world_mut()
        .spawn((
            MudSurface::new(grid(6, 5), SimParams::default()).unwrap(),
            RenderLayers::layer(2),
        ))
        .id();
    app.update();
    for layer in state(&app, f).layer_entities() {
        assert_eq!(
            app.world().get::<RenderLayers>(layer),
            Some(&RenderLayers::layer(2))
        );
    }
}

fn spawn(app: &mut App, lattice: Lattice, layers: MudLayers) -> Entity {
    let surface = MudSurface::new(lattice, SimParams::default()).unwrap();
    let e = app.world_mut().spawn((surface, layers)).id();
    // Two frames: the second sees the handles the first dropped.
    app.update();
    app.update();
    e
}

fn state(app: &App, e: Entity) -> MudRenderState {
    app.world().get::<MudRenderState>(e).unwrap().clone()
}

fn set_layers(app: &mut App, e: Entity, layers: MudLayers) {
    *app.world_mut().get_mut::<MudLayers>(e).unwrap() = layers;
    app.update();
    app.update();
}

/// Every mesh's vertex bytes and every storage buffer's bytes in the assets.
fn asset_bytes(app: &App) -> (Vec<u64>, Vec<u64>) {
    let meshes = app.world().resource::<Assets<Mesh>>();
    let buffers = app.world().resource::<Assets<ShaderBuffer>>();
    let mut m: Vec<u64> = meshes
        .iter()
        .map(|(_, m)| m.get_vertex_buffer_size() as u64)
        .collect();
    let mut b: Vec<u64> = buffers
        .iter()
        .map(|(_, b)| b.data.as_ref().map_or(0, |d| d.len() as u64))
        .collect();
    m.sort_unstable();
    b.sort_unstable();
    (m, b)
}

const NO_LAYERS: MudLayers = MudLayers {
    mud: false,
    springs: false,
    points: false,
};

#[test]
fn a_surface_simulated_only_while_seen_is_held_until_a_layer_is_seen() {
    let mut app = render_app();
    let e = spawn(&mut app, grid(6, 5), MudLayers::default());
    let held = |app: &App| {
        app.world()
            .get::<SurfaceControl>(e)
            .unwrap()
            .is_out_of_sight()
    };
    // Without the component nothing is held, seen or not.
    assert!(!held(&app));
    app.world_mut().entity_mut(e).insert(SimulateWhileSeen);
    app.update();
    // No camera (nothing marks the layers visible): held.
    assert!(held(&app));
    let [mud, ..] = state(&app, e).layer_entities();
    app.world_mut()
        .entity_mut(mud)
        .insert(ViewVisibility::VISIBLE);
    app.update();
    assert!(!held(&app));
    app.world_mut()
        .entity_mut(mud)
        .insert(ViewVisibility::HIDDEN);
    app.update();
    assert!(held(&app));
    // Holding is not a change to the control (which would wake a sleeping surface).
    let control = app.world().entity(e).get_ref::<SurfaceControl>().unwrap();
    assert!(!control.is_changed());
    app.world_mut().entity_mut(e).remove::<SimulateWhileSeen>();
    assert!(!held(&app));
}

#[cfg(feature = "render2d")]
#[test]
fn a_surface_drawn_in_2d_has_2d_meshes_and_material_and_goes_back_to_3d() {
    use bevy::sprite_render::MeshMaterial2d;
    let mut app = render_app();
    let lattice = grid(6, 5);
    let springs_layer = MudLayers {
        springs: true,
        ..Default::default()
    };
    let surface = MudSurface::new(lattice, SimParams::default()).unwrap();
    let e = app
        .world_mut()
        .spawn((surface, springs_layer, MudDraw2d))
        .id();
    for _ in 0..3 {
        app.update();
    }
    let layers = state(&app, e).layer_entities();
    let world = app.world();
    for layer in &layers[..2] {
        assert!(world.get::<Mesh2d>(*layer).is_some());
        assert!(world.get::<Mesh3d>(*layer).is_none());
    }
    for layer in layers {
        assert!(world.get::<MeshMaterial2d<MudMaterial2d>>(layer).is_some());
        assert!(world.get::<MeshMaterial3d<MudMaterial>>(layer).is_none());
        assert!(
            world
                .get::<MeshMaterial3d<MudCellsMaterial>>(layer)
                .is_none()
        );
    }
    // The 2D material binds the buffers the layers' 3D material holds.
    let debug = world.resource::<Assets<MudMaterial>>();
    let m = debug.get(state(&app, e).material()).unwrap();
    let handle = &world
        .get::<MeshMaterial2d<MudMaterial2d>>(layers[0])
        .unwrap()
        .0;
    let two_d = world
        .resource::<Assets<MudMaterial2d>>()
        .get(handle)
        .unwrap();
    assert_eq!(two_d.triangles, m.triangles);
    assert_eq!(two_d.ends, m.ends);
    assert_ne!(m.triangles, m.ends);
    // No longer 2D: new layer entities, drawn in 3D.
    app.world_mut().entity_mut(e).remove::<MudDraw2d>();
    for _ in 0..3 {
        app.update();
    }
    let again = state(&app, e).layer_entities();
    assert_ne!(again, layers);
    let world = app.world();
    assert!(world.get::<Mesh3d>(again[0]).is_some());
    assert!(
        world
            .get::<MeshMaterial3d<MudCellsMaterial>>(again[0])
            .is_some()
    );
    assert!(
        world
            .get::<MeshMaterial2d<MudMaterial2d>>(again[0])
            .is_none()
    );
    assert!(world.get_entity(layers[0]).is_err());
}

#[test]
fn a_base_material_reaches_the_mud_and_its_removal_restores_the_style() {
    let mut app = render_app();
    let e = spawn(&mut app, grid(6, 5), MudLayers::default());
    let base_color = |app: &App| {
        let cells = app.world().resource::<Assets<MudCellsMaterial>>();
        let handle = state(app, e).cells_material().clone();
        cells.get(&handle).unwrap().base.base_color
    };
    assert_eq!(base_color(&app), MudStyle::default().mud_color);
    let red = Color::srgb(0.8, 0.1, 0.1);
    app.world_mut()
        .entity_mut(e)
        .insert(MudBaseMaterial(StandardMaterial::from_color(red)));
    app.update();
    assert_eq!(base_color(&app), red);
    app.world_mut().entity_mut(e).remove::<MudBaseMaterial>();
    app.update();
    assert_eq!(base_color(&app), MudStyle::default().mud_color);
}

#[test]
fn layers_that_are_off_allocate_no_mesh_and_no_buffer() {
    let mut app = render_app();
    let e = spawn(&mut app, grid(12, 10), NO_LAYERS);
    let s = state(&app, e);
    assert_eq!(s.drawn(), NO_LAYERS);
    let (meshes, buffers) = asset_bytes(&app);
    assert!(meshes.is_empty(), "{meshes:?}");
    // Only the 16-byte buffer bound in the place of the others.
    assert_eq!(buffers, vec![EMPTY_BUFFER_BYTES]);
    assert_eq!(
        s.gpu_bytes(),
        (BUFFERS.len() as u64 + 1) * EMPTY_BUFFER_BYTES
    );
    for layer in s.layer_entities() {
        assert!(app.world().get::<Mesh3d>(layer).is_none());
        assert_eq!(
            app.world().get::<Visibility>(layer),
            Some(&Visibility::Hidden)
        );
    }
}

/// The sizes of the buffers a surface of `lattice` with only the mud layer holds, sorted:
/// the empty one, the drying (16 bytes), spring flags and crack crossings (a byte a spring
/// each), positions and initial positions, the triangle table and the rim marks (a byte a
/// point).
fn mud_layer_buffer_bytes(lattice: &Lattice) -> Vec<u64> {
    let (points, springs, tris) = (
        lattice.point_count() as u64,
        lattice.spring_count() as u64,
        lattice.triangles().len() as u64,
    );
    let mut bytes = vec![
        EMPTY_BUFFER_BYTES,
        16,
        springs.next_multiple_of(4),
        springs.next_multiple_of(4),
        8 * points,
        8 * points,
        24 * tris,
        points.next_multiple_of(4),
    ];
    bytes.sort_unstable();
    bytes
}

#[test]
fn the_default_mud_layer_has_only_its_mesh_and_buffers() {
    let mut app = render_app();
    let lattice = grid(12, 10);
    let mud_bytes = mesh::mud_vertex_count(&lattice) as u64 * mesh::VERTEX_BYTES;
    let want = mud_layer_buffer_bytes(&lattice);
    let e = spawn(&mut app, lattice, MudLayers::default());
    let s = state(&app, e);
    assert_eq!(s.drawn(), MudLayers::default());
    let (meshes, buffers) = asset_bytes(&app);
    assert_eq!(meshes, vec![mud_bytes]);
    assert_eq!(buffers, want);
    // The springs layer's rest lengths, breaking strains and ends are the empty one, counted
    // once for each.
    assert_eq!(
        s.gpu_bytes(),
        mud_bytes + want.iter().sum::<u64>() + 3 * EMPTY_BUFFER_BYTES
    );
    let [mud, springs, _] = s.layer_entities();
    assert!(app.world().get::<Mesh3d>(mud).is_some());
    assert!(app.world().get::<Mesh3d>(springs).is_none());
    let material = app.world().resource::<Assets<MudMaterial>>();
    let m = material.get(s.material()).unwrap();
    let b = &s.buffers;
    assert_eq!(m.ends, b.empty);
    assert_eq!(m.positions, *b.get(BufferKind::Positions));
    let cells = app.world().resource::<Assets<MudCellsMaterial>>();
    let p = cells.get(s.cells_material()).unwrap();
    assert_ne!(p.extension.triangles, b.empty);
    assert_eq!(p.extension.triangles, *b.get(BufferKind::Triangles));
    assert_eq!(p.extension.alive, *b.get(BufferKind::Alive));
    assert_eq!(p.extension.positions, m.positions);
    // The mud layer draws with the PBR material, the others with the debugging one.
    assert!(
        app.world()
            .get::<MeshMaterial3d<MudCellsMaterial>>(mud)
            .is_some()
    );
    assert!(
        app.world()
            .get::<MeshMaterial3d<MudMaterial>>(springs)
            .is_some()
    );
}

#[test]
fn a_layer_turned_on_builds_its_mesh_and_turned_off_frees_it() {
    let mut app = render_app();
    let lattice = grid(9, 8);
    let springs = lattice.spring_count() as u64;
    let e = spawn(&mut app, lattice, MudLayers::default());
    let before = asset_bytes(&app);
    set_layers(
        &mut app,
        e,
        MudLayers {
            springs: true,
            ..Default::default()
        },
    );
    let (meshes, buffers) = asset_bytes(&app);
    assert_eq!(meshes.len(), 2);
    assert!(meshes.contains(&(6 * springs * mesh::VERTEX_BYTES)));
    // Rest lengths and breaking strains (4 bytes a spring), ends (8).
    assert_eq!(buffers.iter().filter(|&&b| b == 4 * springs).count(), 2);
    assert!(buffers.contains(&(8 * springs)));
    assert!(state(&app, e).drawn().springs);
    set_layers(&mut app, e, MudLayers::default());
    assert_eq!(asset_bytes(&app), before);
    let s = state(&app, e);
    assert!(app.world().get::<Mesh3d>(s.layer_entities()[1]).is_none());
    set_layers(&mut app, e, NO_LAYERS);
    assert_eq!(asset_bytes(&app), (vec![], vec![EMPTY_BUFFER_BYTES]));
}

#[test]
fn a_new_lattice_on_the_entity_rebuilds_the_render_state() {
    let mut app = render_app();
    let e = spawn(&mut app, grid(6, 5), MudLayers::default());
    // Only the layer entities: a clone of the state would keep its assets alive.
    let old_layers = state(&app, e).layer_entities();
    let lattice = grid(11, 9);
    let mud_bytes = mesh::mud_vertex_count(&lattice) as u64 * mesh::VERTEX_BYTES;
    let want = mud_layer_buffer_bytes(&lattice);
    let surface = MudSurface::new(lattice, SimParams::default()).unwrap();
    app.world_mut().entity_mut(e).insert(surface);
    // The old materials go a frame after their entities, their buffers a frame after them.
    for _ in 0..3 {
        app.update();
    }
    let new = state(&app, e);
    let surface = app.world().get::<MudSurface>(e).unwrap();
    assert!(new.is_built_for(surface.lattice()));
    for layer in old_layers {
        assert!(
            app.world().get_entity(layer).is_err(),
            "old layer {layer} left"
        );
    }
    for layer in new.layer_entities() {
        assert_eq!(
            app.world().get::<ChildOf>(layer).map(|c| c.parent()),
            Some(e)
        );
    }
    // Only the new lattice's mesh and buffers are left.
    assert_eq!(asset_bytes(&app), (vec![mud_bytes], want));
    // New parameters on the same lattice rebuild nothing.
    let mut surface = app.world_mut().get_mut::<MudSurface>(e).unwrap();
    let params = SimParams {
        alpha: 0.7,
        ..surface.params().clone()
    };
    surface.set_params(params).unwrap();
    app.update();
    assert_eq!(state(&app, e).layer_entities(), new.layer_entities());
}

#[test]
fn a_layer_over_the_gpu_limits_is_not_drawn() {
    let mut app = render_app();
    let lattice = grid(10, 10);
    let (springs, tris) = (
        lattice.spring_count() as u64,
        lattice.triangles().len() as u64,
    );
    // The mud's triangle table is one byte over the storage binding limit; the springs and
    // points layers fit.
    app.insert_resource(BufferLimits {
        storage_binding: 24 * tris - 1,
        buffer: u64::MAX,
    });
    let all = MudLayers {
        mud: true,
        springs: true,
        points: true,
    };
    let e = spawn(&mut app, lattice, all);
    let s = state(&app, e);
    assert_eq!(s.drawn(), MudLayers { mud: false, ..all });
    assert_eq!(s.too_large, [true, false, false]);
    let (meshes, buffers) = asset_bytes(&app);
    assert_eq!(meshes.len(), 2);
    assert!(!buffers.contains(&(24 * tris)));
    assert!(app.world().get::<Mesh3d>(s.layer_entities()[0]).is_none());
    let why = s.sizes.over_limit(
        0,
        BufferLimits::get(
            None,
            Some(&BufferLimits {
                storage_binding: 24 * tris - 1,
                buffer: u64::MAX,
            }),
        ),
    );
    assert_eq!(
        why.as_deref(),
        Some(&*format!(
            "its triangle table storage buffer would take {} bytes, over this GPU's \
             max_storage_buffer_binding_size of {} bytes",
            24 * tris,
            24 * tris - 1
        ))
    );

    // The spring mesh over max_buffer_size: the springs layer is not drawn, the others are.
    let mut app2 = render_app();
    app2.insert_resource(BufferLimits {
        storage_binding: u64::MAX,
        buffer: 6 * springs * mesh::VERTEX_BYTES - 1,
    });
    let e = spawn(&mut app2, grid(10, 10), all);
    assert_eq!(
        state(&app2, e).drawn(),
        MudLayers {
            springs: false,
            ..all
        }
    );

    // Positions over the limit: no layer at all.
    let mut app3 = render_app();
    app3.insert_resource(BufferLimits {
        storage_binding: 8,
        buffer: u64::MAX,
    });
    let e = spawn(&mut app3, grid(4, 4), all);
    assert_eq!(state(&app3, e).drawn(), NO_LAYERS);
    assert_eq!(asset_bytes(&app3), (vec![], vec![EMPTY_BUFFER_BYTES]));
}

#[test]
fn a_layer_naming_more_elements_than_its_vertices_hold_is_not_drawn() {
    let mut sizes = LayerSizes::of(&grid(4, 4));
    assert_eq!(sizes.over_limit(2, BufferLimits::NONE), None);
    sizes.elements[2] = (1 << 28) + 1;
    let why = sizes.over_limit(2, BufferLimits::NONE).unwrap();
    assert!(why.contains("more than its vertices can hold"), "{why}");
}

#[test]
fn a_million_points_take_48_bytes_per_spring_with_the_mud_and_44_with_the_springs() {
    let lattice = grid(1000, 1000);
    let springs = lattice.spring_count() as u64;
    assert_eq!(springs, 2_996_001);
    let sizes = LayerSizes::of(&lattice);
    // Mud: its mesh (17 970 012 vertices of 4 bytes: nine a triangle for its three pieces,
    // 5 994 for the floor), positions and initial positions, a byte per spring of flags and
    // one of crack crossings, the triangle table (24 bytes for each of 1 996 002 triangles), a
    // byte per point of rim marks, the drying (16 bytes) and the empty buffer four times (for
    // the springs layer's three and as itself).
    let mud_only = sizes.gpu_bytes([true, false, false]);
    let mud_mesh = 4 * (9 * 1_996_002 + 5_994);
    assert_eq!(
        mud_only,
        mud_mesh + 2 * 8_000_000 + 2 * 2_996_004 + 47_904_048 + 1_000_000 + 16 + 4 * 16
    );
    assert_eq!(mud_only, 142_776_184);
    // 47.7 bytes per spring, within 48 (docs/rendering.md gives the earlier layouts' figures).
    assert_eq!(mud_only / springs, 47);
    assert!(mud_only < 48 * springs);
    // The springs layer alone: its mesh (6 vertices a spring), positions, flags, rest
    // lengths, breaking strains, ends, and the empty buffer for the mud's five and as itself.
    let springs_only = sizes.gpu_bytes([false, true, false]);
    assert_eq!(
        springs_only,
        24 * springs + 8_000_000 + 2_996_004 + 16 * springs + 6 * 16
    );
    assert_eq!(springs_only / springs, 43);
    // Uploaded in a frame: positions, flags and the drying (3.7 bytes per spring; the
    // crossings, a byte a spring, only in frames springs broke), and with the springs layer
    // rest lengths and breaking strains too.
    let mud_uploads = sizes.upload_bytes([true, false, false]);
    assert_eq!(mud_uploads, 8_000_000 + 2_996_004 + 16);
    assert_eq!(
        sizes.upload_bytes([true, true, false]),
        mud_uploads + 8 * springs
    );
    // Every layer.
    let every = sizes.gpu_bytes([true; 3]);
    assert_eq!(every - 16, 283_620_140 + 2_996_004 + 16);
    assert_eq!((every - 16) / springs, 95);
}

#[test]
fn a_style_with_a_nan_is_drawn_with_that_field_s_default() {
    let style = MudStyle {
        curl: f32::NAN,
        thickness: f32::INFINITY,
        ..MudStyle::default()
    };
    assert_eq!(style.non_finite_fields(), ["thickness", "curl"]);
    assert_eq!(style.finite(), MudStyle::default());
    assert!(MudStyle::default().non_finite_fields().is_empty());
    let look = uniform(&style, 1.0, style.mud_color);
    assert_eq!(look, uniform(&MudStyle::default(), 1.0, style.mud_color));
    assert!(look.extra.is_finite() && look.sizes.is_finite());
}

#[test]
fn arrays_shorter_than_the_lattice_are_not_uploaded() {
    let mut app = render_app();
    let e = spawn(&mut app, grid(5, 5), MudLayers::default());
    let world = app.world();
    let (surface, s) = (
        world.get::<MudSurface>(e).unwrap(),
        world.get::<MudRenderState>(e).unwrap(),
    );
    let points = world.get::<SurfacePoints>(e).unwrap().clone();
    let springs = world.get::<SurfaceSprings>(e).unwrap().clone();
    assert!(fits_render_state(surface, s, &points, &springs));
    let short_points = SurfacePoints::default();
    assert!(!fits_render_state(surface, s, &short_points, &springs));
    let short_springs = SurfaceSprings::default();
    assert!(!fits_render_state(surface, s, &points, &short_springs));
}

#[test]
fn a_drawn_surface_keeps_its_crack_crossings_and_places_them_again_when_springs_break() {
    use super::edges::CrackEdges;
    use crate::plugin::SurfaceSprings;
    let mut app = render_app();
    let lattice = grid(24, 24);
    let e = spawn(&mut app, lattice.clone(), MudLayers::default());
    let bytes = |app: &App| {
        (app.world().get::<CrackEdges>(e))
            .expect("a drawn mud layer has crossings")
            .crossings
            .bytes()
            .to_vec()
    };
    assert!(bytes(&app).iter().all(|&b| b == 128));
    // A crack across the rows, between the lattice's directions: its crossings move off the
    // springs' middles onto its line.
    let x0 = lattice.positions();
    let line = 1.13;
    let crossed: Vec<usize> = (lattice.springs().iter().enumerate())
        .filter(|(_, [a, b])| (x0[*a as usize].x - line) * (x0[*b as usize].x - line) < 0.0)
        .map(|(s, _)| s)
        .collect();
    let mut springs = app.world_mut().get_mut::<SurfaceSprings>(e).unwrap();
    for &s in &crossed {
        springs.kill(s).unwrap();
    }
    app.update();
    let placed = bytes(&app);
    assert!(crossed.iter().filter(|&&s| placed[s] != 128).count() > crossed.len() / 4);
    // Nothing broke since: nothing is placed again.
    let tick = app
        .world()
        .entity(e)
        .get_ref::<CrackEdges>()
        .unwrap()
        .last_changed();
    app.update();
    let again = app
        .world()
        .entity(e)
        .get_ref::<CrackEdges>()
        .unwrap()
        .last_changed();
    assert_eq!(tick, again);
    // The mud layer switched off: no crossings kept.
    set_layers(&mut app, e, NO_LAYERS);
    assert!(app.world().get::<CrackEdges>(e).is_none());
}
