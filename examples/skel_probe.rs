use adf::{mesh, operator::{LaplaceBeltrami, MassKind}, field, skeleton::{self, SkeletonOptions, NodeKind}, progress::Progress, eigen::Backend};
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let t: f64 = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(1.0);
    let levels: usize = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(3);
    let m = match args[0].as_str() {
        "ellipsoid" => { let mut s = mesh::icosphere(4); for p in &mut s.positions { p[0] *= 2.5; } s }
        "bumps" => { let mut s = mesh::icosphere(5); let dirs = [[1.0,0.0,0.0],[-1.0,0.0,0.0],[0.0,1.0,0.0],[0.0,-1.0,0.0],[0.0,0.0,1.0]]; for p in &mut s.positions { let mut r = 1.0; for d in &dirs { let c: f64 = p[0]*d[0]+p[1]*d[1]+p[2]*d[2]; r += 1.2*((c-1.0)*12.0).exp(); } *p = [p[0]*r,p[1]*r,p[2]*r]; } s }
        "torus" => mesh::torus(1.0, 0.35, 60, 20),
        path => mesh::load(path).unwrap(),
    };
    let op = LaplaceBeltrami::new(&m, MassKind::Lumped).unwrap();
    let opts = SkeletonOptions { t, levels, ..Default::default() };
    let tmin = *opts.level_ts().last().unwrap();
    let pairs = field::solve_for_adf(&op, tmin, &Default::default(), Backend::Cpu, &Default::default(), &Progress::hidden()).unwrap();
    let a = skeleton::skeletonize(&m, &op, &pairs, &opts, &Default::default()).unwrap();
    let s = &a.skeleton;
    println!("{}: k={} levels {:?} joints {} improvement {} tips {} bones {} loops {} segments {} per-level {:?}", args[0], pairs.len(), s.levels, s.count(NodeKind::Joint), s.count(NodeKind::Improvement), s.count(NodeKind::Tip), s.bones.len(), s.loops(), a.segments, a.bones_per_level);
}
