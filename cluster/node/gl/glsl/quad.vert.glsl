#version 430
// A full-viewport quad: the viewport is the brick's screen rectangle, so
// exactly the covered pixels run the ray caster.
in vec2 in_pos;
void main() {
    gl_Position = vec4(in_pos, 0.0, 1.0);
}
