fn main() {
    println!("pkmctl");
}
