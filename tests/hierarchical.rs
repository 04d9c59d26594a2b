//! Hierarchical radiosity: the furnace and energy balance in a closed cube and a closed
//! furnished room, agreement with the dense solver on the Cornell box, no leaf receiving
//! more than its links could bring, and link counts that grow sub-quadratically with the
//! scene.

mod common;

use common::{case_scene, data, run};
use glam::Vec3;
use radiosity::evaluate::{self, Matching};
use radiosity::form_factor::kernel::point_to_polygon;
use radiosity::mesh::hierarchy::NO_NODE;
use radiosity::mesh::Resolution;
use radiosity::pipeline::{self, Error, Quality, Settings};
use radiosity::progress::Progress;
use radiosity::scene::{cornell_box, generate, Material, SceneBuilder};
use radiosity::solve::{Method, SolveError};

fn hierarchical(display: usize) -> Settings {
    let mut s = Settings::default();
    s.solver.method = Method::Hierarchical;
    s.solver.tolerance = Some(1e-9);
    s.resolution = Resolution::ElementCount(display);
    s
}

#[test]
fn furnace_and_energy_balance_in_the_closed_cube() {
    // Every face emits E and reflects 0.5: B = E / (1 - rho) everywhere.
    let scene = case_scene("case3a_cube_furnace_rho0.5");
    let out = run(&scene, &hierarchical(2000));
    let expected = scene.materials[0].exitance()[0] as f64 / 0.5;
    let (mut sum, mut area) = (0.0, 0.0);
    for (e, b) in out.mesh.elements.iter().zip(&out.solution.radiosity) {
        sum += e.area as f64 * b[0];
        area += e.area as f64;
    }
    let mean = sum / area / expected - 1.0;
    let worst = out
        .lit
        .radiosity
        .iter()
        .map(|b| (b[0] as f64 / expected - 1.0).abs())
        .fold(0.0, f64::max);
    let e = &out.report.solve.energy;
    // Measured: mean +0.14 %, worst vertex 3.7 % (on the cube's edges; -0.07 % and 3.9 %
    // with cluster receivers judged against a tenth of the scene's mean emitted radiosity
    // rather than their own, 9.5 % worst with their own but without the display evaluating
    // the nearest clusters' links at the vertex; 7.1 % before the
    // push took the receivers' slopes, the small leaves along the edges, which the display
    // takes near sources from, having their ancestors' light unchanged). A third of the
    // light crosses cluster links. Before their points' model was corrected by the
    // clusters' parts: +0.43 % and 7.8 % (links from clusters spanning an edge of the cube
    // were 5.9 % high), and +0.49 % once flat clusters' lobes were exact, the order-two
    // expansion's errors having offset part of it. Sources taken as points rather than
    // disks: +0.94 %. The target is 0.5 %.
    assert!(mean.abs() < 3e-3, "mean radiosity off by {mean}");
    assert!(worst < 0.05, "a display vertex is off by {worst}");
    // Closed: all that is emitted is absorbed, and what leaves the surfaces arrives at them
    // (the links' net error, measured 0.15 %); the balance closes to the solve's tolerance.
    assert!((e.absorbed[0] / e.emitted[0] - 1.0).abs() < 5e-3, "{e:?}");
    assert!(e.escaped[0].abs() < 5e-3 * e.emitted[0], "{e:?}");
    assert!(e.relative_imbalance[0].abs() < 1e-6, "{e:?}");
}

#[test]
fn a_closed_cube_of_reflectance_one_is_refused_and_an_open_one_lets_all_its_light_out() {
    // With every face reflecting all it receives, the closed cube keeps its light for ever:
    // B = E + rho F B has no solution.
    let mut scene = case_scene("case3a_cube_furnace_rho0.5");
    for m in &mut scene.materials {
        m.reflectance = [1.0; 3];
    }
    let closed = pipeline::run(&scene, &hierarchical(500), &Progress::none());
    assert!(
        matches!(closed, Err(Error::Solve(SolveError::NoSolution { .. }))),
        "{:?}",
        closed.err()
    );
    // Open, without its floor, it absorbs nothing, and lets out through the opening all
    // that it emits.
    scene
        .polygons
        .retain(|p| !p.vertices.iter().all(|v| v.z == 0.0));
    let out = run(&scene, &hierarchical(500));
    let e = &out.report.solve.energy;
    assert_eq!(e.absorbed, [0.0; 3], "{e:?}");
    // What escapes is what the leaves send through the opening: sum A B F(x -> floor),
    // with the point-to-polygon factor at each leaf's centroid (the cube is empty and
    // convex, so nothing is in the way).
    let floor =
        [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)].map(|(x, y)| glam::DVec3::new(x, y, 0.0));
    let through: f64 = (out.mesh.elements.iter())
        .zip(&out.solution.radiosity)
        .map(|(el, b)| {
            let (x, n) = (el.centroid.as_dvec3(), el.normal.as_dvec3());
            el.area as f64 * b[0] * point_to_polygon(x, n, &floor, glam::DVec3::Z)
        })
        .sum();
    // Measured: 1.1 % short of the emitted power (0.22 % while the cluster links' factors
    // came from the points model between their centres, which errs the other way here).
    // The leaves' radiosity comes from the push, which hands a receiver's children its
    // average; the centroids' factors differ from it by as much.
    assert!(
        (through / e.emitted[0] - 1.0).abs() < 1.5e-2,
        "{through} vs {e:?}"
    );
}

/// A scene builder with two materials: a black light (emission 10) and a grey of
/// reflectance 0.5.
fn light_and_grey(name: &str) -> (SceneBuilder, u32, u32) {
    let mut b = SceneBuilder::new(name);
    let light = b.material(Material {
        name: "light".into(),
        reflectance: [0.0; 3],
        emission: [10.0; 3],
    });
    let grey = b.material(Material {
        name: "grey".into(),
        reflectance: [0.5; 3],
        emission: [0.0; 3],
    });
    (b, light, grey)
}

#[test]
fn coplanar_squares_exchange_nothing_and_settle_in_one_pass() {
    // Side by side in one plane, neither sees the other: no links, and the grey square stays
    // dark. (Each pass refined again from the top cluster, to the most passes allowed.)
    let (mut b, light, grey) = light_and_grey("coplanar");
    let square = |x: f32| {
        [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)].map(|(u, v)| Vec3::new(x + u, v, 0.0))
    };
    b.face("light", square(0.0).to_vec(), light);
    b.face("grey", square(1.0).to_vec(), grey);
    let scene = b.build().unwrap();
    let out = run(&scene, &hierarchical(50));
    let h = out.report.hierarchy.as_ref().unwrap();
    assert_eq!((h.links, h.passes), (0, 1), "{h:?}");
    for (el, b) in out.mesh.elements.iter().zip(&out.solution.radiosity) {
        let expected = if el.material == grey {
            0.0
        } else {
            10.0 * std::f64::consts::PI
        };
        assert!((b[0] - expected).abs() < 1e-4, "{b:?}");
    }
}

#[test]
fn refinement_makes_at_most_the_passes_allowed() {
    // The Cornell box settles after 3 passes at the default tolerance (measured).
    let scene = cornell_box();
    for (most, expected) in [(1, 1), (2, 2), (8, 3)] {
        let mut s = Settings::preset(Quality::Preview);
        s.solver.method = Method::Hierarchical;
        s.hierarchy.link_tolerance = 3e-3;
        s.hierarchy.max_passes = most;
        let out = run(&scene, &s);
        let h = out.report.hierarchy.as_ref().unwrap();
        assert_eq!(h.passes, expected, "at most {most}: {h:?}");
        assert!(out.report.solve.residual < 1e-3, "{:?}", out.report.solve);
    }
}

#[test]
fn a_flat_cluster_of_emitters_lights_a_far_patch_by_its_cosine() {
    // A 1 m square light of 4 x 4 tiles 5 m above a 0.1 m floor patch: at a loose
    // tolerance the patch takes all of it through one link from the tiles' cluster, whose
    // lobe is a single clamped cosine (the order-two expansion is 6 % high toward its
    // normal, which points straight at the patch).
    let (mut b, light, grey) = light_and_grey("panel");
    for i in 0..4 {
        for j in 0..4 {
            let (x, y) = (-0.5 + 0.25 * i as f32, -0.5 + 0.25 * j as f32);
            let tile = vec![
                Vec3::new(x, y, 5.0),
                Vec3::new(x, y + 0.25, 5.0),
                Vec3::new(x + 0.25, y + 0.25, 5.0),
                Vec3::new(x + 0.25, y, 5.0),
            ];
            b.face("light", tile, light);
        }
    }
    let patch = [(-0.05, -0.05), (0.05, -0.05), (0.05, 0.05), (-0.05, 0.05)];
    b.face(
        "patch",
        patch.iter().map(|&(x, y)| Vec3::new(x, y, 0.0)).collect(),
        grey,
    );
    let scene = b.build().unwrap();
    let mut s = hierarchical(1);
    s.hierarchy.link_tolerance = 1.0;
    let out = run(&scene, &s);
    let h = out.report.hierarchy.as_ref().unwrap();
    assert!(h.cluster_links >= 1, "{h:?}");
    // Exact: the light's point-to-polygon factor at the patch's centre (its corners see
    // 0.2 % less), 0.012572. Measured: the leaf +0.55 %, the error of taking the tiles'
    // clusters as points ((size / distance)^2 is 4 %), the display's vertices +0.04 to
    // +0.17 %; the order-two lobe gives +6.4 %, and the display without the disk term and
    // the link's correction +1.0 %.
    let square = [(-0.5, -0.5), (-0.5, 0.5), (0.5, 0.5), (0.5, -0.5)]
        .map(|(x, y)| glam::DVec3::new(x, y, 5.0));
    let f = point_to_polygon(glam::DVec3::ZERO, glam::DVec3::Z, &square, -glam::DVec3::Z);
    let exitance = scene.materials[light as usize].exitance()[0] as f64;
    let expected = 0.5 * exitance * f;
    let surface = scene
        .surfaces
        .iter()
        .position(|s| s.name == "patch")
        .unwrap();
    for (e, b) in out.mesh.elements.iter().zip(&out.solution.radiosity) {
        if e.surface as usize == surface {
            assert!(
                (b[0] / expected - 1.0).abs() < 0.015,
                "{} vs {expected}",
                b[0]
            );
        }
    }
    for (p, b) in out.lit.positions.iter().zip(&out.lit.radiosity) {
        if p.z < 1.0 {
            assert!(
                (b[0] as f64 / expected - 1.0).abs() < 0.015,
                "{b:?} vs {expected}"
            );
        }
    }
}

#[test]
fn no_link_joins_two_parts_of_a_convex_sphere() {
    // A sphere of 2,000 triangles under a square light, nothing else: no part of a convex
    // surface sees another, so no link may carry light between two of the sphere's nodes.
    // The cluster model's factor knows only its ends' six-axis projected areas; the shadow
    // rays' finding that no pair of points faces is what tells it that two sides of the
    // sphere see nothing of each other.
    let (mut b, light, grey) = light_and_grey("sphere");
    let square = [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)];
    b.face(
        "light",
        square.iter().map(|&(x, z)| Vec3::new(x, 2.0, z)).collect(),
        light,
    );
    generate::add_sphere(&mut b, Vec3::ZERO, 0.5, 2000, grey);
    let scene = b.build().unwrap();
    let out = run(&scene, &hierarchical(1));
    let solution = out.hierarchy.as_ref().unwrap();
    let h = &solution.hierarchy;
    // Whether a node lies wholly on the sphere.
    let on_sphere = |id: u32| {
        let n = h.node(id);
        if n.is_patch() {
            n.material == grey
        } else {
            (h.clusters[n.children as usize].roots.clone()).all(|r| h.node(r).material == grey)
        }
    };
    let inside = (solution.links.iter())
        .filter(|l| l.coupling() > 0.0 && on_sphere(l.receiver) && on_sphere(l.source))
        .count();
    let links = solution.links.len();
    assert!(links > 100, "{links} links");
    assert_eq!(
        inside, 0,
        "{inside} of {links} links join two parts of the sphere"
    );
    // Exact: below 0.3 of the radius under the centre the sphere sees nothing of the
    // light (its tangent planes leave the whole square behind), so it is black there.
    // With those links its brightest vertex there read 2.2 % of the top's brightest.
    let (mut dark, mut top) = (0.0f32, 0.0f32);
    for (p, b) in out.lit.positions.iter().zip(&out.lit.radiosity) {
        if p.y < -0.15 {
            dark = dark.max(b[0]);
        } else if p.y > 0.45 && p.y < 1.0 {
            top = top.max(b[0]);
        }
    }
    assert!(
        top > 0.0 && dark <= 1e-9 * top,
        "{dark} below, {top} on top"
    );
}

#[test]
fn agrees_with_the_dense_solver_on_the_cornell_box() {
    let scene = cornell_box();
    let probes = evaluate::load_probes(&data("cornell_box/probes.json")).unwrap();
    let mut dense = Settings::default();
    dense.solver.method = Method::GaussSeidel;
    let dense = run(&scene, &dense);
    let hier = run(&scene, &hierarchical(2000));
    // Surface by surface, the area-weighted mean radiosity of the two solutions.
    let means = |out: &radiosity::pipeline::Output| {
        let mut m = vec![(0.0f64, 0.0f64); scene.surfaces.len()];
        for (e, b) in out.mesh.elements.iter().zip(&out.solution.radiosity) {
            let s = &mut m[e.surface as usize];
            s.0 += e.area as f64 * (b[0] + b[1] + b[2]);
            s.1 += e.area as f64;
        }
        m.into_iter().map(|(b, a)| b / a).collect::<Vec<_>>()
    };
    let (a, b) = (means(&dense), means(&hier));
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (y / x - 1.0).abs())
        .fold(0.0, f64::max);
    // Measured: the leaves' means agree within 16 % (lowest on the block faces, whose leaves
    // along the floor come out dark); the gathered display scores 1.04 % on the probes at this
    // seed against the dense solver's 1.2 %. Seeds spread by 0.1 % about their mean (0.971 %
    // over sixteen, 0.91 to 1.04 %; 1.013 % before receivers near a footprint, not only those
    // its edge crosses, were judged more tightly). Earlier: 1.01 % with five times the usual
    // rays, not ten, to the sources that bring a vertex much and whose shaft is not clear,
    // 1.06 % before partly visible links into receivers crossed by a footprint's edge were
    // judged more tightly, 1.32 % before sources that bring a vertex much of its light cast
    // their rays again from it whatever their link found, 1.39 % before shadow rays were
    // weighted by their kernels, fixed in number before casting and cast for each child of a
    // split source. Without the sources' first moments 2.34 % (ceiling 2.2 % low), without
    // the blocks' footprints left out of the floor's leaves 3.0 %, and with links gathering
    // from split sources' averages rather than their children 4.0 %.
    assert!(worst < 0.2, "surface means differ by {worst}");
    let score = evaluate::score(&hier.lit, &probes, Matching::default());
    assert!(score.overall.rel_rms < 0.011, "{}", score.overall.rel_rms);
    // Along the blocks' contact with the floor, their faces' lowest probes (1.65 cm up):
    // 2.18 % now, 2.50 % with the contact judged like any other receiver.
    let contact: Vec<_> = probes
        .iter()
        .filter(|p| p.surface.contains("block_side") && p.position[1] < 0.03)
        .cloned()
        .collect();
    assert!(contact.len() >= 16, "{} contact probes", contact.len());
    let score = evaluate::score(&hier.lit, &contact, Matching::default());
    assert!(score.overall.rel_rms < 0.024, "{}", score.overall.rel_rms);
    let h = hier.report.hierarchy.as_ref().unwrap();
    assert!(h.leaves > 1000 && h.links > h.leaves, "{h:?}");
}

#[test]
fn the_presets_buy_accuracy_with_links_on_the_cornell_box() {
    // The default solver at each preset but `reference` (10 s): a tighter link tolerance
    // and a finer display at each step.
    let scene = cornell_box();
    let probes = evaluate::load_probes(&data("cornell_box/probes.json")).unwrap();
    let [preview, default, high] = [Quality::Preview, Quality::Default, Quality::High].map(|q| {
        let out = run(&scene, &Settings::preset(q));
        let h = out
            .report
            .hierarchy
            .clone()
            .expect("the hierarchical solver");
        let score = evaluate::score(&out.lit, &probes, Matching::default());
        (score.overall.rel_rms, h.links)
    });
    // Measured, seed 1: 5.83 %, 0.92 % and 0.72 % probe error; 67 k, 266 k and 626 k links.
    assert!(preview.0 < 0.07, "preview {preview:?}");
    assert!(default.0 < 0.011, "default {default:?}");
    assert!(
        high.0 < 0.8 * default.0,
        "high {high:?} against default {default:?}"
    );
    assert!(preview.1 < default.1 && 2 * default.1 < high.1);
}

#[test]
fn no_leaf_receives_more_than_its_links_bring_unoccluded() {
    // The solver carries each link's irradiance across its receiver along how the kernel
    // and the visibility vary over it, to every leaf below. Where a sliver of a source
    // shows, the visibility's slope (a plane through a few rays' outcomes) over the small
    // visibility once brought some leaves twice what every link above them could bring
    // unoccluded (seed 2; at seed 3 it made the tall block's face by the floor 43 % too
    // green, from the green wall). Measured now: at most 0.86 of it.
    let scene = cornell_box();
    for seed in 1..=3 {
        let mut settings = hierarchical(1);
        settings.hierarchy.seed = seed;
        let out = run(&scene, &settings);
        let solution = out.hierarchy.expect("a hierarchical solution");
        let h = &solution.hierarchy;
        let mut worst = 0.0f64;
        for id in 0..h.len() as u32 {
            if !h.node(id).is_leaf() || solution.is_buried(id) {
                continue;
            }
            // What the links of the leaf and of each patch above it bring, unoccluded, at
            // the point of the receiver that the kernel favours most.
            let (mut bound, mut a, mut root) = ([0.0; 3], id, id);
            while a != NO_NODE && h.node(a).is_patch() {
                let r = h.node(a);
                for l in solution.links_of(a) {
                    let s = h.node(l.source);
                    let most = if s.is_patch() {
                        solution.radiosity[l.source as usize]
                    } else {
                        let w = (r.centre - s.centre).normalize();
                        solution.cluster_intensity(l.source, w)
                    };
                    let f = (l.factor + l.spread / r.area) as f64;
                    for c in 0..3 {
                        bound[c] += f * most[c];
                    }
                }
                root = a;
                a = r.parent;
            }
            let from = solution.from_clusters(root);
            let material = h.node(id).material;
            let (rho, e) = (solution.reflectance(material), solution.exitance(material));
            let b = solution.radiosity[id as usize];
            for c in (0..3).filter(|&c| rho[c] > 0.05) {
                let received = (b[c] - e[c]) / rho[c];
                worst = worst.max(received / (bound[c] + from[c]).max(1e-9));
            }
        }
        assert!(
            worst < 1.0,
            "seed {seed}: a leaf receives {worst} times the bound"
        );
    }
}

#[test]
fn links_grow_sub_quadratically_with_the_scene() {
    let links = |triangles: usize| {
        let scene = generate::room(triangles);
        let out = run(&scene, &hierarchical(1));
        let h = out.report.hierarchy.unwrap();
        (scene.polygons.len(), h.links)
    };
    let (p1, l1) = links(1_000);
    let (p2, l2) = links(8_000);
    let growth = (l2 as f64 / l1 as f64).ln() / (p2 as f64 / p1 as f64).ln();
    // Quadratic would be 2; measured 0.56 from 1k to 16k triangles.
    assert!(
        growth < 1.0,
        "links {l1} -> {l2} for {p1} -> {p2} polygons: exponent {growth}"
    );
}

#[test]
fn the_closed_room_absorbs_what_it_emits() {
    // Tables, legs and clustered spheres: light reaches most surfaces through cluster
    // links, whose projected areas and shadow rays must neither lose nor make energy.
    let out = run(&generate::room(1_000), &hierarchical(1));
    let e = &out.report.solve.energy;
    let ratio = e.absorbed[0] / e.emitted[0];
    // Measured: 0.979 (0.973 before each child of a split source took its own visibility,
    // 0.949 with more rays cast only where the first few agreed, 0.957 before the sources'
    // first moments were gathered, 0.943 before cluster links' points' model was corrected
    // by their parts and flat clusters' lobes were made exact). Much of the rest leaves the
    // ceiling around the light panels, which hang 1 mm below it with one-sided, black
    // backs: patches straddling a panel's edge average its dark part above with the lit
    // part beside it.
    assert!(
        (0.965..1.01).contains(&ratio),
        "absorbed {ratio} of emitted: {e:?}"
    );
    let h = out.report.hierarchy.as_ref().unwrap();
    assert!(h.cluster_links > 0, "{h:?}");
    // The display follows the leaves (the floor alone is one polygon split into hundreds),
    // four alike shown as one: at least a quarter as many display cells as leaves, each at
    // least one displayed triangle. Measured: 52.3 k leaves, 18.5 k display elements.
    assert!(
        out.lit.triangles.len() >= out.report.mesh.elements
            && 4 * out.report.mesh.elements >= h.leaves,
        "{} triangles, {} display elements for {} leaves",
        out.lit.triangles.len(),
        out.report.mesh.elements,
        h.leaves
    );
}

#[test]
fn how_many_rays_a_link_casts_does_not_bias_its_visibility() {
    // The room's walls and its floor and ceiling, partly hidden from one another by the
    // table and the light panel: the share of their unoccluded coupling that the links
    // see, from the usual shadow rays and from four times as many. They differ by 0.1, 0.7
    // and 0.4 % at seeds 1 to 3; when 16 more rays were cast only where the first 4
    // agreed, by 1.6 % at seed 1 (and by 7 % on one wall against Monte Carlo).
    let scene = generate::room(1_000);
    let seen_share = |rays: usize| {
        let mut s = hierarchical(1);
        s.hierarchy.shadow_rays = rays;
        let out = run(&scene, &s);
        let solution = out.hierarchy.expect("a hierarchical solution");
        let h = &solution.hierarchy;
        let (mut seen, mut all) = (0.0, 0.0);
        for l in &solution.links {
            let (r, s) = (h.node(l.receiver), h.node(l.source));
            // The generator adds the floor, the ceiling, then the four walls.
            let wall_from_floor_or_ceiling =
                r.is_patch() && s.is_patch() && (2..6).contains(&r.polygon) && s.polygon < 2;
            if wall_from_floor_or_ceiling {
                seen += (r.area * l.factor * l.visibility) as f64;
                all += (r.area * l.factor) as f64;
            }
        }
        seen / all
    };
    let (usual, many) = (seen_share(4), seen_share(16));
    assert!((0.8..0.95).contains(&many), "{many}");
    assert!(
        (usual / many - 1.0).abs() < 0.012,
        "{usual} from the usual rays, {many} from four times as many"
    );
}
