// MechaTag plate, ray-traced: a second renderer, independent of raf-sim's.
// Written from the development sample's scene description
// (shared/data/mechatag-dev/README.md); render_plates.py declares the
// variables below on the command line (Declare=NAME=VALUE) and turns the
// pinhole render into the distorted, defocused camera image.
//
// Frames. The scene is built in OpenCV's camera frame (x right, y down,
// z forward, mm); POV-Ray is left-handed with y up, so everything passes
// through Flip (y -> -y) at the end. The plate lives in its own frame
// (x right, y up, z out of the top face, z = 0 on top) and is placed by the
// matrix Pose (the rotation of rvec and tvec_mm, OpenCV convention).
#version 3.7;

// ---- parameters (defaults: a through-hole PMMA plate under the ring light)
#ifndef (Steel)      #declare Steel = 0; #end       // 0 PMMA, 1 steel
#ifndef (Blind)      #declare Blind = 0; #end       // 0 through, 1 blind
#ifndef (RingLight)  #declare RingLight = 1; #end   // 1 ring light, 0 room light
// rotation matrix rows (plate -> camera) and translation, mm
#ifndef (R00) #declare R00 = 1; #declare R01 = 0; #declare R02 = 0;
              #declare R10 = 0; #declare R11 = -1; #declare R12 = 0;
              #declare R20 = 0; #declare R21 = 0; #declare R22 = -1; #end
#ifndef (T0) #declare T0 = 0; #declare T1 = 0; #declare T2 = 150; #end
// pinhole camera (the true one, before distortion); the image size is +W/+H
#ifndef (FX) #declare FX = 2048; #end
#ifndef (FY) #declare FY = 2048.8192; #end
#ifndef (CX) #declare CX = 962.8; #end
#ifndef (CY) #declare CY = 597.1; #end
#ifndef (GrainSeed) #declare GrainSeed = 1; #end
// 1: diffuse interreflection (radiosity): light that the face and the hole's
// bottom scatter lights the hole's wall, which the lights alone graze
#ifndef (Radiosity) #declare Radiosity = 0; #end
// Materials and lights (render_plates.py --declare NAME=VALUE). The defaults
// bring the holes' look near the development sample's on its distances
// (services/sim/povray/appearance.py; README.md, "How it compares"): the
// illuminator a disc of light round the lens rather than a ring of points,
// a PMMA dim enough that the saturating face leaves the cone just below
// white, steel that shows the ring light mostly by its metallic lobe (a
// blind hole's cone, tilted 31 degrees, is dark), and a broad room light.
#ifndef (RingDisc)       #declare RingDisc = 1; #end     // 0: 16 points on the ring
#ifndef (RingPower)      #declare RingPower = 2.0; #end
#ifndef (PMMADiffuse)    #declare PMMADiffuse = 0.6; #end
#ifndef (SteelDiffuse)   #declare SteelDiffuse = 0.12; #end
#ifndef (SteelSpecular)  #declare SteelSpecular = 0.45; #end
#ifndef (SteelRoughness) #declare SteelRoughness = 0.03; #end
#ifndef (SteelBump)      #declare SteelBump = 0.25; #end
#ifndef (SteelReflection) #declare SteelReflection = 0.25; #end
#ifndef (RoomPower)      #declare RoomPower = 0.95; #end
#ifndef (RoomPanel)      #declare RoomPanel = 1000; #end  // mm across
#ifndef (RoomX)          #declare RoomX = 175; #end       // its centre, plate frame
#ifndef (RoomZ)          #declare RoomZ = 450; #end
#ifndef (FillPower)      #declare FillPower = 0.15; #end
// White PMMA is translucent: light that enters the lit face scatters
// through the material and leaves anywhere near, the hole's wall and bottom
// too, so the wall, which the lights only graze, is not dark. This share of
// what the hole's surfaces send back comes from the face's light (emitted
// at that share of the face's radiance), the rest from their own (their
// diffuse scaled down by it): 0 opaque, the default (services/sim/povray/
// README.md, "Translucency, tried and left off").
#ifndef (PMMATranslucency) #declare PMMATranslucency = 0; #end
// PMMA is a dielectric (n 1.49): its surface reflects by Fresnel's law,
// little head-on and nearly all at grazing incidence, where the camera sees
// a hole's wall (0: no reflection).
#ifndef (PMMAFresnel)    #declare PMMAFresnel = 1; #end

#declare W = image_width;
#declare H = image_height;

global_settings {
  assumed_gamma 1.0
  max_trace_level 6
  ambient_light rgb 0
  #if (Radiosity)
    // converged where it matters, at the hole's wall: against a render with
    // twice the rays, a finer error bound and a 2.5x finer reuse, these
    // differ by 0.1-0.6 grey on average within 1.5 r of a hole; the first
    // settings (count 150, error_bound 0.6, pretrace_end 0.01) by 0.3-1.6,
    // up to 29 grey on the wall (services/sim/povray/README.md)
    radiosity {
      pretrace_start 0.08 pretrace_end 0.005
      count 800 nearest_count 10 error_bound 0.25 recursion_limit 2
      low_error_factor 0.5 gray_threshold 0 brightness 1 minimum_reuse 0.005
    }
  #end
}

// ---- camera: pixel i's centre at (i + 0.5) / W across `right`, so the
// direction is shifted to put the principal point at (CX, CY) in OpenCV's
// pixel-centre convention
camera {
  perspective
  location <0, 0, 0>
  direction <(W / 2 - 0.5 - CX) / FX, (CY - H / 2 + 0.5) / FY, 1>
  right <W / FX, 0, 0>
  up <0, H / FY, 0>
}

#declare Flip = transform { scale <1, -1, 1> };
#declare Pose = transform {
  matrix <R00, R10, R20,  R01, R11, R21,  R02, R12, R22,  T0, T1, T2>
};

// ---- plate geometry (mm, plate frame)
#declare PlateW = 70;
#declare PlateH = 50;
#declare Thick = (Blind ? 12 : 3);
#declare HoleDepth = 3;                       // blind: cylinder depth
#declare ConeHalf = 59;                       // 118-degree drill point
#declare Small = <-7.5, 0, 0>;
#declare Large = <7.5, 0, 0>;

#macro HoleCutter(C, D)
  #local Rr = D / 2;
  #if (Blind)
    // The cone starts a micrometre above the cylinder's end: where the two
    // met exactly, the cylinder's flat end cap and the cone's base shared a
    // plane, and the renderer showed that cap (a flat bottom lit like the
    // face, speckled) over much of the cone. The lip it leaves is 1.7 um.
    #local Overlap = 0.001;
    union {
      cylinder { C + <0, 0, 1>, C - <0, 0, HoleDepth>, Rr }
      cone { C - <0, 0, HoleDepth - Overlap>, Rr,
             C - <0, 0, HoleDepth + Rr / tan(radians(ConeHalf))>, 0 }
    }
  #else
    cylinder { C + <0, 0, 1>, C - <0, 0, Thick + 1>, Rr }
  #end
#end

// PMMA: white, fine grain, a mild specular lobe; `Emission` and `Diffuse`
// differ between the face and a translucent hole's surfaces (HoleTex).
#macro PMMATexture(Emission, Diffuse)
  texture {
    pigment { rgb PMMAPigment }
    normal { granite 0.04 scale 0.35 translate GrainSeed * <3.1, 1.7, 0> }
    finish { ambient 0 emission Emission diffuse Diffuse specular 0.12 roughness 0.02
             #if (PMMAFresnel > 0) reflection { 0, PMMAFresnel fresnel on } conserve_energy
             #else reflection 0 #end }
  }
#end
#declare PMMAPigment = 0.86;
#declare PMMA = PMMATexture(0, PMMADiffuse);
// brushed: bumps stretched along x (plate frame), a metallic lobe and a
// blurred reflection of the dark room
#declare SteelTex = texture {
  pigment { rgb <0.62, 0.63, 0.65> }
  normal { bumps SteelBump scale <6, 0.025, 0.025> translate GrainSeed * <3.1, 1.7, 0> }
  finish { ambient 0 diffuse SteelDiffuse metallic specular SteelSpecular roughness SteelRoughness
           reflection { SteelReflection metallic } }
};

// The face's irradiance by the lights, the scale of the translucent glow:
// the illuminator's falloff at the plate's distance, or the room panel's
// and the fill's incidence on the face (their directions in the plate
// frame).
#declare PlateDistance = vlength(<T0, T1, T2>);
#declare FaceIrradiance = (RingLight ? RingPower * 2 / (1 + pow(PlateDistance / 150, 2))
                                     : RoomPower * RoomZ / vlength(<RoomX, 120, RoomZ>) +
                                       FillPower * 600 / vlength(<-200, -300, 600>));
#declare HoleTex = PMMATexture(PMMATranslucency * PMMADiffuse * PMMAPigment * FaceIrradiance,
                               PMMADiffuse * (1 - PMMATranslucency));
#declare Plate = difference {
  box { <-PlateW / 2, -PlateH / 2, -Thick>, <PlateW / 2, PlateH / 2, 0> }
  // the hole's surfaces are the cutters' (their own texture, when glowing)
  object { HoleCutter(Small, 8) #if (!Steel & PMMATranslucency > 0) texture { HoleTex } #end }
  object { HoleCutter(Large, 10) #if (!Steel & PMMATranslucency > 0) texture { HoleTex } #end }
  texture { #if (Steel) SteelTex #else PMMA #end }
  #if (!Steel & PMMAFresnel > 0) interior { ior 1.49 } #end
};

// dark matte table 40 mm under the plate's top face
#declare Table = plane { z, -40
  texture { pigment { rgb 0.06 } finish { ambient 0 diffuse 0.9 specular 0 } }
};

object { Plate transform { Pose } transform { Flip } }
object { Table transform { Pose } transform { Flip } }

// ---- lights
#if (RingLight & RingDisc)
  // the illuminator as a disc 40 mm across round the lens (an area light):
  // every point the camera sees is lit from the camera's own direction too
  light_source {
    <0, 0, 0>
    rgb RingPower
    area_light <40, 0, 0>, <0, 40, 0>, 9, 9
    adaptive 1 jitter circular orient
    fade_distance 150 fade_power 2
    transform { Flip }
  }
#elseif (RingLight)
  // coaxial ring around the lens, 40 mm across, intensity falling off as
  // 1/d^2 from the ring (fade_distance sets the level at the plate)
  #declare N = 16;
  #declare I = 0;
  #while (I < N)
    light_source {
      <20 * cos(2 * pi * I / N), 20 * sin(2 * pi * I / N), 0>
      rgb RingPower / N
      fade_distance 150 fade_power 2
      transform { Flip }
    }
    #declare I = I + 1;
  #end
#else
  // dim broad room light: a panel RoomPanel mm across above the plate and to
  // the side (plate frame), jittered so the blind holes' insides shade
  // smoothly
  light_source {
    <RoomX, 120, RoomZ>
    rgb RoomPower
    area_light <RoomPanel, 0, 0>, <0, RoomPanel, 0>, 6, 6
    adaptive 1 jitter circular orient
    transform { Pose } transform { Flip }
  }
  // faint fill from everywhere else (walls, ceiling)
  light_source { <-200, -300, 600> rgb FillPower shadowless transform { Pose } transform { Flip } }
#end
